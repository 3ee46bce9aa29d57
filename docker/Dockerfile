# One image for the API and the worker: `modsynth serve ...` or `modsynth worker`.
# Build from the repository root:  docker build -f docker/Dockerfile -t modsynth .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    MODSYNTH_DATA_DIR=/data

# check_urdf (liburdfdom-tools) lets operators validate downloaded URDFs in the container
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends liburdfdom-tools \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY modsynth ./modsynth
COPY engine ./engine
COPY service ./service
COPY worker ./worker
# the example task specs, for `docker run modsynth design examples/paper_case.json --out /data/out`
COPY examples ./examples
RUN pip install . && useradd --system --create-home modsynth && mkdir -p /data && chown modsynth /data

USER modsynth
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2)"

ENTRYPOINT ["modsynth"]
# the embedded default: API + 2 workers on SQLite under /data
CMD ["serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]

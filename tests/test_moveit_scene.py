"""The ``.scene`` file of the MoveIt package, read by a line-by-line transcription of
MoveIt's own parser, its poses checked against scipy's reading of the spec's rpy."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.test_moveit_export import SPEC
from modsynth.engine.export.moveit_scene import scene_text


class _Stream:
    """The parts of std::istream the parser uses: operator>> on tokens, getline, tellg/seekg."""

    def __init__(self, text: str):
        self.s, self.i = text, 0

    def getline(self) -> str:
        j = self.s.find("\n", self.i)
        j = len(self.s) if j < 0 else j
        line, self.i = self.s[self.i:j], min(j + 1, len(self.s))
        return line

    def token(self) -> str:
        while self.i < len(self.s) and self.s[self.i].isspace():
            self.i += 1
        j = self.i
        while j < len(self.s) and not self.s[j].isspace():
            j += 1
        if j == self.i:
            raise EOFError("end of stream")
        tok, self.i = self.s[self.i:j], j
        return tok

    def num(self) -> float:
        return float(self.token())

    def uint(self) -> int:
        tok = self.token()
        assert tok.isdigit(), f"expected an unsigned integer, got {tok!r}"
        return int(tok)


def _pose(st: _Stream) -> tuple[np.ndarray, np.ndarray]:
    """utilities::readPoseFromText: x y z, then rx ry rz rw (Eigen::Quaterniond(rw, rx, ry, rz))."""
    t = np.array([st.num() for _ in range(3)])
    q = np.array([st.num() for _ in range(4)])  # x y z w
    return t, q


def _shape(st: _Stream):
    """shapes::constructShapeFromText (moveit/geometric_shapes src/shape_operations.cpp)."""
    kind = st.token()
    if kind == "sphere":
        return kind, (st.num(),)
    if kind == "box":
        return kind, tuple(st.num() for _ in range(3))
    if kind in ("cylinder", "cone"):
        return kind, (st.num(), st.num())
    if kind == "plane":
        return kind, tuple(st.num() for _ in range(4))
    if kind == "mesh":
        v, t = st.uint(), st.uint()
        verts = [[st.num() for _ in range(3)] for _ in range(v)]
        tris = [[st.uint() for _ in range(3)] for _ in range(t)]
        return kind, (verts, tris)
    raise AssertionError(f"Unknown shape type: {kind!r}")


def load_geometry(text: str) -> tuple[str, dict]:
    """PlanningScene::loadGeometryFromStream (moveit/moveit2
    moveit_core/planning_scene/src/planning_scene.cpp), returning (scene name, objects)."""
    st = _Stream(text)
    name = st.getline()
    pos = st.i
    line = st.getline()
    while st.i < len(st.s) and (not line or line[0] != "*"):
        line = st.getline()
    new_format = " " in st.getline().strip()
    st.i = pos
    objects: dict[str, dict] = {}
    while True:
        marker = st.token()
        assert st.i < len(st.s), "Bad input stream when loading marker in scene geometry"  # in.eof()
        if marker == "*":
            oid = st.getline().strip()
            assert st.i < len(st.s), "Bad input stream when loading object_id in scene geometry"
            pose = _pose(st) if new_format else (np.zeros(3), np.array([0, 0, 0, 1.0]))
            shapes = []
            for _ in range(st.uint()):
                shape = _shape(st)
                shapes.append((shape, _pose(st), tuple(st.num() for _ in range(4))))
            subframes = {}
            if new_format:
                for _ in range(st.uint()):
                    sub = st.token()
                    subframes[sub] = _pose(st)
            objects.setdefault(oid, {"pose": pose, "shapes": [], "subframes": subframes})["shapes"] += shapes
        elif marker == ".":
            return name, objects
        else:
            raise AssertionError(f"Unknown marker in scene geometry file: {marker}")


def _matrix(q_xyzw: np.ndarray) -> np.ndarray:
    assert np.linalg.norm(q_xyzw) == pytest.approx(1.0, abs=1e-12)
    return Rotation.from_quat(q_xyzw).as_matrix()


OBSTACLES = [*SPEC["obstacles"],
             {"type": "box", "name": "big crate", "size": [0.3, 0.3, 0.3], "position": [1, 2, 3], "rpy": [np.pi, 0, 0]},
             {"type": "box", "size": [0.1, 0.1, 0.1], "position": [0, 0, -1], "rpy": [0.0, np.pi, 0.5]},
             {"type": "box", "size": [0.1, 0.1, 0.1], "rpy": [3.0, -1.2, 2.9]},
             # the types the obstacle helper adds (one branch each in engine/export/moveit_scene.py)
             {"type": "cylinder", "name": "post", "radius": 0.05, "length": 0.4, "position": [0.4, 0.4, 0.2],
              "rpy": [0.3, 0.0, 0.0]},
             {"type": "sphere", "name": "ball", "radius": 0.07, "position": [-0.3, 0.2, 0.5]}]


def test_scene_reads_back_with_moveits_parser() -> None:
    name, objects = load_geometry(scene_text("modsynth_arm", OBSTACLES))
    assert name == "modsynth_arm"
    assert list(objects) == ["big_crate", "tetra", "big_crate_2", "obstacle_3", "obstacle_4", "post", "ball"]
    for ob, (oid, got) in zip(OBSTACLES, objects.items()):
        t, q = got["pose"]
        assert t == pytest.approx(ob.get("position", [0, 0, 0]), abs=1e-15), oid
        R = Rotation.from_euler("xyz", ob.get("rpy", [0, 0, 0])).as_matrix()  # URDF rpy: fixed axes x, y, z
        np.testing.assert_allclose(_matrix(q), R, atol=1e-12, err_msg=oid)
        assert len(got["shapes"]) == 1 and got["subframes"] == {}
        (kind, params), (st, sq), color = got["shapes"][0]
        assert kind == ob["type"] and st.tolist() == [0, 0, 0] and sq.tolist() == [0, 0, 0, 1] and color == (0, 0, 0, 0)
        expected = {"box": lambda: tuple(ob["size"]), "mesh": lambda: (ob["vertices"], ob["faces"]),
                    "cylinder": lambda: (ob["radius"], ob["length"]), "sphere": lambda: (ob["radius"],)}[kind]()
        assert params == expected, oid


def test_package_scene_has_the_specs_obstacles_in_the_world_frame(moveit_cli) -> None:
    """The package of the session's one real ``design --moveit`` run of SPEC (tests/conftest.py)."""
    from tests.test_moveit_export import ROBOT

    assert moveit_cli.returncode == 0, moveit_cli.stderr
    text = (moveit_cli.pkg / "config" / f"{ROBOT}.scene").read_text()
    name, objects = load_geometry(text)
    assert name == ROBOT and list(objects) == ["big_crate", "tetra"]
    assert scene_text(ROBOT, []) == f"{ROBOT}\n.\n"  # no obstacles: an empty scene MoveIt accepts
    assert load_geometry(scene_text(ROBOT, [])) == (ROBOT, {})

"""The design stages are pure: importing them loads neither FastAPI nor SQLAlchemy."""
import subprocess
import sys

STAGES = ["kinematics", "link_model", "collision", "objective", "synthesis", "module_mapping",
          "as_built", "mass_model", "combinations", "urdf_export", "bom", "composition", "ik",
          "validity", "planning", "timing", "motion", "pipeline", "replan", "remap", "path_review", "plots",
          "viewer", "pages", "design_search", "cobra", "cobra_tolerance", "mesh_files", "task_imports",
          "grid_pull", "tolerance", "moveit_export", "moveit_scene", "trajectory_export", "exports", "dynamics"]


def test_stages_import_no_web_or_database_layer():
    code = ("import sys\n"
            + "".join(f"import worker.{m}\n" for m in STAGES)
            + "bad = sorted(k for k in sys.modules if k.split('.')[0] in ('fastapi', 'sqlalchemy', 'starlette'))\n"
            + "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"stages pulled in: {out.stdout.strip()}"

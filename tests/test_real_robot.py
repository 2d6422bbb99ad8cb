"""The measured Franka Panda (``example panda-real``): the model's set-up, and the full run's
targets (slow)."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from hopfield_id.cli import main
from hopfield_id.studies import real_robot

DATA = Path(__file__).resolve().parents[1] / "data" / "panda_gaz2019"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="the repository's Panda record")


def test_the_gpl_record_is_not_in_the_package() -> None:
    root = importlib.resources.files("hopfield_id")
    names = {p.name for p in Path(str(root)).rglob("*")}
    assert not {n for n in names if n.startswith("exciting_traj") or "GPL" in n}


@needs_data
def test_arm_model_matches_the_authors_frames_and_has_no_hand() -> None:
    model = real_robot.panda_arm_model(real_robot.read_author_bounds(DATA))
    assert model.n_joints == 7 and model.n_parameters == 64
    assert real_robot.dh_frame_deviation(model, count=10) < 1e-12
    assert model.link_parameters_nominal[-1][0] == pytest.approx(0.735522)  # link 7 alone
    lo, hi = model.friction_bounds["coulomb"]
    assert np.all(lo == 0) and np.all(hi == 100)


@needs_data
def test_a_missing_record_is_a_one_line_error(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["example", "panda-real", "--data", str(tmp_path), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "--data" in err and "Traceback" not in err


@pytest.mark.slow
@needs_data
def test_panda_real_targets() -> None:
    result = real_robot.run_panda_real(DATA)
    err = result.validation_error
    # the consistent estimator: at or below the authors' published model on every joint
    assert np.all(err["consistent"] <= err["published"])
    assert result.feasibility["pseudo_inertia_min_eigenvalue_along_run"] >= -1e-9
    assert result.feasibility["mass_matrix_min_eigenvalue_logged_states"] > 0
    # batch LS on the same rows is not a physical robot (as the independent check found)
    assert result.info["batch_ls_mass_matrix_min_eigenvalue"] < 0
    # the reference figures of the independent check, to their printed precision, for the
    # rows computed the same way (URDF nominal; batch LS is computed on scaled rows here)
    np.testing.assert_allclose(err["urdf_nominal"],
                               [16.31, 4.30, 5.97, 4.22, 33.28, 19.19, 97.81], atol=0.05)
    # the recommended estimator within the 1.1x target of batch LS on every joint (measured:
    # 1.007 on its worst joint, j1; j6 0.983)
    assert np.max(err["recommended"] / err["batch_ls"]) <= 1.1
    assert np.max(err["rls"] / err["batch_ls"]) < 1.01

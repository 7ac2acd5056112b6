"""``spherekit flow`` without weights: tanimg-dis by default, its warnings and refusals; evaluate and train with DIS."""

from __future__ import annotations

import pytest

from .helpers import assert_user_error, run_cli, run_without, smooth_image, write_png

torch = pytest.importorskip("torch")
pytest.importorskip("cv2")

from spherekit.flow import get_model  # noqa: E402
from spherekit.io import read_flow  # noqa: E402

H, W = 64, 128
TINY = ["--device", "cpu", "--iters", "1"]
DEFAULT_LINE = "spherekit flow: no --model or --checkpoint given: using tanimg-dis (OpenCV DIS on 80 tangent images"


def _lines(err: str) -> list[str]:
    """stderr's lines, without the one-time kernel compile notices."""
    return [ln for ln in err.strip().splitlines() if not ln.startswith("spherekit: compiling ")]


@pytest.fixture
def frames(tmp_path):
    write_png(tmp_path / "a.png", smooth_image(H, W))
    write_png(tmp_path / "b.png", smooth_image(H, W, seed=1))
    return tmp_path


def test_flow_without_model_or_checkpoint_uses_tanimg_dis(frames, capsys):
    code, out, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--device", "cpu")
    assert code == 0, err
    lines = _lines(err)
    assert len(lines) == 1 and lines[0].startswith(DEFAULT_LINE), err
    assert "random weights" not in err
    assert out.startswith(f"wrote {frames / 'o.flo'} (flow {H}x{W}, --model tanimg-dis, weight-free, ")
    assert read_flow(frames / "o.flo").shape == (2, H, W)


@pytest.mark.parametrize("name", ["tanimg-dis", "erp-dis"])
def test_flow_with_a_named_weight_free_model_says_nothing(frames, capsys, name):
    code, out, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--model", name,
                             "--device", "cpu")
    assert code == 0, err
    assert _lines(err) == []
    assert f"--model {name}, weight-free" in out


def test_a_learned_model_without_checkpoint_still_warns(frames, capsys):
    code, out, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--model", "raft",
                             *TINY)
    assert code == 0, err
    assert "warning: no --checkpoint given, the network has random weights" in err and "tanimg-dis" not in err


def test_a_checkpoint_without_model_is_prior_raft(frames, capsys):
    torch.save(get_model("prior-raft").state_dict(), frames / "p.pth")
    code, out, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--checkpoint",
                             frames / "p.pth", *TINY)
    assert code == 0, err
    assert "--model prior-raft, 1 iteration" in out and _lines(err) == []


@pytest.mark.parametrize("command", [["flow", "a.png", "b.png", "o.flo"], ["evaluate", "--dataset", "synthetic"]])
def test_a_checkpoint_for_a_weight_free_model_is_refused(frames, capsys, monkeypatch, command):
    monkeypatch.chdir(frames)
    (frames / "w.pth").write_bytes(b"")
    code, _, err = run_cli(capsys, *command, "--model", "tanimg-dis", "--checkpoint", "w.pth")
    assert_user_error(code, err, "--checkpoint: --model tanimg-dis is weight-free", "it takes no checkpoint")
    assert not (frames / "o.flo").exists()


def test_evaluate_a_weight_free_model_without_checkpoint(frames, capsys):
    code, out, err = run_cli(capsys, "evaluate", "--dataset", "synthetic", "--size", "64", "--synthetic-length", "1",
                             "--model", "erp-dis", "--json", frames / "m.json", *TINY)
    assert code == 0, err
    assert "evaluated --model erp-dis on 1 pair(s) of synthetic" in out
    code, _, err = run_cli(capsys, "evaluate", "--dataset", "synthetic", "--model", "raft")
    assert_user_error(code, err, "--checkpoint is required for --model raft")


def test_train_refuses_a_weight_free_model(frames, capsys):
    code, _, err = run_cli(capsys, "train", "--dataset", "synthetic", "--model", "tanimg-dis", "--save-dir",
                           frames / "run", *TINY)
    assert_user_error(code, err, "--model tanimg-dis is weight-free", "there is nothing to train")
    assert not (frames / "run").exists()


def test_flow_without_opencv_names_the_extra(frames):
    res = run_without(("cv2",), ["flow", "a.png", "b.png", "o.flo", "--device", "cpu"], cwd=frames)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert_user_error(res.returncode, res.stderr, "spherekit flow: error: ", 'pip install "spherekit[dis]"')
    assert not (frames / "o.flo").exists()

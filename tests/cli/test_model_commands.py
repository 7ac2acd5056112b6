"""``spherekit flow / train / evaluate``: any registered model, one-line errors before any work, progress, reports."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import pytest

from spherekit.cli import main

from .helpers import assert_user_error, run_cli, smooth_image, write_png

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.usefixtures("small_planar_views")  # tanimg-raft and cubemap-raft on few small views

from spherekit.flow import get_model, list_models, model_spec
from spherekit.io import read_flow

#: the registered models with weights (the weight-free ones: tests/flow/test_flow_dis.py)
LEARNED = [name for name in list_models() if model_spec(name).learned]
#: one learned model per way a model is built and trained (planar, dual-view with attention, planar on the
#: sphere, PWC-net's pyramid, a training recipe of its own): `evaluate` and `train` share their code paths
#: across the models of a family; tests/flow covers every model through the library
FAMILIES = ["raft", "prior-gma", "cubemap-raft", "pwc", "slof-raft"]
H, W = 32, 64
TINY = ["--device", "cpu", "--iters", "1"]
SYNTHETIC = ["--dataset", "synthetic", "--size", "64", "--synthetic-length", "2"]


@pytest.fixture
def frames(tmp_path):
    """Two small frames and a checkpoint of every registered model in `tmp_path`."""
    write_png(tmp_path / "a.png", smooth_image(H, W))
    write_png(tmp_path / "b.png", smooth_image(H, W, seed=1))
    (tmp_path / "garbage.pth").write_bytes(b"not a checkpoint at all")
    return tmp_path


def _checkpoint(tmp_path, name):
    torch.manual_seed(0)
    path = tmp_path / f"{name}.pth"
    torch.save(get_model(name).state_dict(), path)
    return path


# ---------------------------------------------------------------- every registered model


@pytest.mark.parametrize("command", ["flow", "train", "evaluate"])
def test_help_lists_every_registered_model(capsys, command):
    code, out, _ = run_cli(capsys, command, "--help")
    assert code == 0 and "examples:" in out
    text = " ".join(out.split()).replace("- ", "-")  # argparse wraps lines, also after hyphens
    assert f"a registered model: {', '.join(list_models())} " in text


def test_top_level_help_names_the_registered_models(capsys):
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0
    text = " ".join(out.split()).replace("- ", "-")  # argparse wraps lines, also after hyphens
    models = f"--model {', '.join(list_models())}; needs torch)"
    for command, what in (("flow", "estimate optical flow with a flow model"), ("train", "train a flow model"),
                          ("evaluate", "evaluate a flow model's checkpoint on a dataset")):
        assert f"{command} {what} ({models}" in text
    assert "PriOr-RAFT" not in out


@pytest.mark.parametrize("name", LEARNED)
def test_flow_with_every_registered_model(frames, capsys, name):
    code, out, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--model", name,
                             "--checkpoint", _checkpoint(frames, name), *TINY)
    assert code == 0, err
    assert read_flow(frames / "o.flo").shape == (2, H, W)
    assert out.startswith(f"wrote {frames / 'o.flo'} (flow {H}x{W}, --model {name}, 1 iteration, ")
    assert err == ""  # no warning (a checkpoint was given) and no progress bar off a terminal


@pytest.mark.parametrize("name", FAMILIES)
def test_evaluate_with_a_model_of_each_family(frames, capsys, name):
    code, out, err = run_cli(capsys, "evaluate", "--checkpoint", _checkpoint(frames, name), *SYNTHETIC,
                             "--model", name, "--limit", "1", "--json", frames / "m.json", *TINY)
    assert code == 0, err
    assert f"evaluated --model {name} on 1 pair(s) of synthetic" in out and f"wrote {frames / 'm.json'}" in out
    assert err == ""


@pytest.mark.parametrize("name", FAMILIES)
def test_train_with_a_model_of_each_family(frames, capsys, name):
    code, out, err = run_cli(capsys, "train", *SYNTHETIC, "--model", name, "--steps", "1", "--batch-size", "1",
                             "--num-workers", "0", "--save-dir", frames / "run", *TINY)
    assert code == 0, err
    assert f"wrote {frames / 'run' / 'final.pth'} and {frames / 'run' / 'state.pth'} (step 1, --model {name}" in out
    assert err == ""
    state = torch.load(frames / "run" / "final.pth", weights_only=True)
    assert state.keys() == get_model(name).state_dict().keys()


# ---------------------------------------------------------------- user errors: one line, the option named


@pytest.mark.parametrize("argv, fragments", [
    (["flow", "a.png", "b.png", "o.flo", "--checkpoint", "garbage.pth"],
     ("--checkpoint garbage.pth is not a PyTorch checkpoint",)),
    (["flow", "a.png", "b.png", "o.flo", "--checkpoint", "gma.pth", "--model", "raft"],
     ("--checkpoint gma.pth does not fit --model raft: checkpoint",)),
    (["flow", "a.png", "b.png", "o.flo", "--checkpoint", "missing.pth"], ("--checkpoint not found: missing.pth",)),
    (["flow", "a.png", "b.png", "o.flo", "--device", "tpu9"], ("--device 'tpu9' is not a torch device",
                                                               "available: cpu")),
    (["flow", "a.png", "b.png", "o.flo", "--device", "cuda:99"], ("--device cuda:99", "available: cpu")),
    # regression: said "'cpu' devices are not available here; available: cpu"
    (["flow", "a.png", "b.png", "o.flo", "--device", "cpu:1"], ("--device cpu:1: cpu takes no device index, pass cpu",
                                                                "available: cpu")),
    (["flow", "a.png", "b.png", "o.txt"], ("OUT must be a flow file",)),
    (["flow", "a.png", "garbage.pth", "o.flo"], ("IMAGE2 garbage.pth is not a readable image",)),
    (["flow", "a.png", "b.png", "o.flo", "--iters", "0"], ("argument --iters: must be an integer >= 1, got 0",)),
    (["flow", "a.png", "b.png", "o.flo", "--model", "raft", "--view", "x45"], ("--view needs a dual-view model",)),
    (["flow", "a.png", "b.png", "o.flo", "--bogus"], ("unrecognized arguments: --bogus",)),
    (["flow", "a.png"], ("the following arguments are required: IMAGE2, OUT",)),
    (["flow", "a.png", "b.png", "o.flo", "--model", "no-such-model"], ("argument --model: invalid choice",)),
    # evaluate checks every option before it loads the (here unreadable) checkpoint
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "mpf", "--root", "nowhere"],
     ("--root nowhere not found",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "mpf"], ("--root is required for --dataset mpf",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--limit", "0"],
     ("argument --limit: must be an integer >= 1, got 0",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--protocol", "kitti"],
     ("argument --protocol: invalid choice: 'kitti'",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--model", "raft", "--orthogonal"],
     ("--orthogonal needs a dual-view model",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--size", "100000"],
     ("--size 100000:", "of memory, more than")),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--device", "cuda:99"],
     ("--device cuda:99",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--limit", "1", "--size", "64"],
     ("--checkpoint garbage.pth is not a PyTorch checkpoint",)),
    (["evaluate", "--checkpoint", "garbage.pth", "--dataset", "synthetic", "--bogus"],
     ("unrecognized arguments: --bogus",)),
    (["evaluate", "--dataset", "synthetic"], ("--checkpoint is required for --model prior-raft",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--size", "100000"],
     ("--size 100000: training on 100000 x 200000 panoramas (--batch-size 6) needs about", "of memory")),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--size", "76"], ("--size must be a multiple of 8",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--resume", "garbage.pth"],
     ("--resume garbage.pth is not a PyTorch checkpoint", "expected a training state")),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--resume", "raft.pth"],
     ("--resume raft.pth: not a training state saved by train()",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--restore-ckpt", "missing.pth"],
     ("--restore-ckpt not found: missing.pth",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--steps", "0"], ("argument --steps: must be",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--device", "tpu9"], ("--device 'tpu9'",)),
    (["train", "--dataset", "flowscape", "--root", "a.png", "--save-dir", "run"], ("--root a.png is not a folder",)),
    (["train", "--dataset", "synthetic", "--save-dir", "run", "--bogus"], ("unrecognized arguments: --bogus",)),
    (["train", "--dataset", "synthetic"], ("the following arguments are required: --save-dir",)),
])
def test_user_errors_are_one_line_before_any_work(frames, capsys, monkeypatch, argv, fragments):
    if "cuda:99" in argv and torch.cuda.device_count() > 99:
        pytest.skip("this machine has 100 GPUs")
    _checkpoint(frames, "raft")
    _checkpoint(frames, "gma")
    monkeypatch.chdir(frames)
    before = sorted(p.name for p in frames.iterdir())
    code, out, err = run_cli(capsys, *argv)
    assert_user_error(code, err, *fragments)
    assert sorted(p.name for p in frames.iterdir()) == before  # nothing written, no folder created


def test_cuda_on_a_machine_without_it(frames, capsys, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    code, _, err = run_cli(capsys, "flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--device", "cuda")
    assert_user_error(code, err, "--device cuda:", "available: cpu")
    assert not (frames / "o.flo").exists()


def test_train_refuses_to_replace_a_run_but_resumes_it(frames, capsys):
    """A second run into the same --save-dir is refused (files untouched); --resume continues it; --force replaces."""
    argv = ["train", *SYNTHETIC, "--model", "raft", "--steps", "1", "--batch-size", "1", "--num-workers", "0",
            "--save-dir", frames / "run", *TINY]
    assert run_cli(capsys, *argv)[0] == 0
    run = frames / "run"
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()}
    assert set(before) == {"final.pth", "state.pth"}
    code, _, err = run_cli(capsys, *argv, "--seed", "7")
    assert_user_error(code, err, "--save-dir", "final.pth", "already exists; pass --force to overwrite")
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in run.iterdir()} == before
    resumed = [*argv[:argv.index("--steps")], "--steps", "2", *argv[argv.index("--steps") + 2:]]
    code, out, err = run_cli(capsys, *resumed, "--resume", run / "state.pth")
    assert code == 0, err
    assert "(step 2, --model raft" in out and torch.load(run / "state.pth", weights_only=True)["step"] == 2
    # resuming another run's state into this folder would replace this run's files
    other = frames / "other"
    assert run_cli(capsys, *[a if a != run else other for a in argv])[0] == 0
    code, _, err = run_cli(capsys, *resumed, "--resume", other / "state.pth")
    assert_user_error(code, err, "already exists; pass --force")
    assert run_cli(capsys, *argv, "--seed", "7", "--force")[0] == 0
    assert torch.load(run / "state.pth", weights_only=True)["step"] == 1


def test_train_restore_ckpt_of_another_model(frames, capsys):
    code, _, err = run_cli(capsys, "train", *SYNTHETIC, "--model", "gma", "--restore-ckpt",
                           _checkpoint(frames, "raft"), "--save-dir", frames / "run", *TINY)
    assert_user_error(code, err, "--restore-ckpt", "does not fit --model gma")
    assert not (frames / "run").exists()


def test_unexpected_failures_exit_1_and_point_to_debug(frames, capsys, monkeypatch):
    from spherekit.cli import _flow_run as infer

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(infer, "estimate_flow", broken)
    argv = ["flow", frames / "a.png", frames / "b.png", frames / "o.flo", "--model", "raft", *TINY]
    code, _, err = run_cli(capsys, *argv)
    assert code == 1 and err.strip().splitlines()[-1] == \
        "spherekit flow: error: ZeroDivisionError: a bug (rerun with --debug for the traceback)"
    with pytest.raises(ZeroDivisionError):
        main([str(a) for a in argv] + ["--debug"])


# ---------------------------------------------------------------- progress only on a terminal


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_flow_shows_iterations_on_a_terminal(frames, capsys, monkeypatch):
    pytest.importorskip("tqdm")
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    code = main(["flow", str(frames / "a.png"), str(frames / "b.png"), str(frames / "o.flo"), "--model", "raft",
                 "--device", "cpu", "--iters", "3"])
    assert code == 0
    shown = terminal.getvalue()
    assert "flow: 100%" in shown and "3/3" in shown and "iter" in shown
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["train", *SYNTHETIC, "--steps", "2", "--batch-size", "1", "--num-workers", "0", "--model", "raft",
     "--save-dir", "run", *TINY],
    ["make-dataset", "data", "--sequences", "2", "--frames", "2", "--height", "8"],
    ["flow", "a.png", "b.png", "o.flo", "--model", "raft", *TINY],
])
def test_no_progress_bars_off_a_terminal(frames, argv):
    env = dict(os.environ, COLUMNS="80")
    res = subprocess.run([sys.executable, "-m", "spherekit", *argv], capture_output=True, text=True, cwd=frames,
                         timeout=300, env=env)
    assert res.returncode == 0, res.stderr
    assert "%|" not in res.stderr and "\r" not in res.stderr
    assert "wrote " in res.stdout


def test_make_dataset_shows_progress_on_a_terminal(tmp_path):
    pytest.importorskip("tqdm")
    pty = pytest.importorskip("pty")
    import termios
    import threading

    leader, follower = pty.openpty()
    termios.tcsetwinsize(follower, (24, 80))  # a new terminal is 0 columns wide: no room for a bar
    chunks: list[bytes] = []

    def read() -> None:  # drain the terminal while the command runs (its buffer is small)
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:
                return
            if not chunk:
                return
            chunks.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        res = subprocess.run([sys.executable, "-m", "spherekit", "make-dataset", str(tmp_path / "d"),
                              "--sequences", "2", "--frames", "2", "--height", "8"],
                             stdout=subprocess.PIPE, stderr=follower, text=True, timeout=300)
    finally:
        os.close(follower)
        reader.join(timeout=30)
        os.close(leader)
    shown = b"".join(chunks)
    assert res.returncode == 0, shown
    assert b"sequences: 100%" in shown and b"2/2" in shown, shown

"""``spherekit train`` end to end: synthetic data, DataLoader workers, CSV log, DDP (gloo, 2 processes)."""

from __future__ import annotations

import csv
import importlib
import math
import os
import socket

import pytest

torch = pytest.importorskip("torch")

from spherekit.flow import get_model
from spherekit.flow.training import loop as train_mod

cli_train = importlib.import_module("spherekit.cli.train")  # the module (the package's ``train`` attribute too)

_ARGS = ["--dataset", "synthetic", "--size", "64", "--iters", "1", "--batch-size", "1", "--device", "cpu",
         "--threads", "1", "--synthetic-length", "8"]


def test_main_on_synthetic_data_with_workers(tmp_path) -> None:
    log = tmp_path / "log.csv"
    code = cli_train.main([*_ARGS, "--steps", "2", "--num-workers", "2", "--save-dir", str(tmp_path / "ck"),
                           "--save-every", "1", "--csv", str(log)])
    assert code == 0
    assert {p.name for p in (tmp_path / "ck").iterdir()} == {"1.pth", "2.pth", "final.pth", "state.pth"}
    rows = list(csv.DictReader(log.open()))
    assert [int(r["step"]) for r in rows] == [1, 2]
    assert cli_train.main([*_ARGS, "--steps", "3", "--num-workers", "0", "--save-dir", str(tmp_path / "ck"),
                           "--csv", str(log), "--resume", str(tmp_path / "ck" / "state.pth")]) == 0
    rows = list(csv.DictReader(log.open()))  # the log is appended to, header once
    assert [int(r["step"]) for r in rows] == [1, 2, 3]
    assert all(math.isfinite(float(r["loss"])) and float(r["loss"]) > 0 for r in rows)
    assert {"lr", "A-epe", "B-epe"} <= set(rows[0])
    state = torch.load(tmp_path / "ck" / "final.pth", weights_only=True)
    assert not any(k.startswith("module.") for k in state) and len(state) == 217


def test_main_argument_errors(tmp_path, capsys) -> None:
    assert cli_train.main(["--dataset", "mpf", "--save-dir", str(tmp_path)]) == 2
    assert "--root is required for --dataset mpf" in capsys.readouterr().err
    assert cli_train.main([*_ARGS[:2], "--size", "60", "--save-dir", str(tmp_path)]) == 2
    assert "argument --size: must be an integer >= 64, got 60" in capsys.readouterr().err
    assert cli_train.main([*_ARGS[:2], "--size", "68", "--save-dir", str(tmp_path)]) == 2
    assert "--size must be a multiple of 8" in capsys.readouterr().err


def _batch(H: int = 64, W: int = 128) -> dict:
    g = torch.Generator().manual_seed(0)
    im1 = torch.rand(1, 3, H, W, generator=g) * 255
    return {"image1": im1, "image2": im1.roll(2, -1), "flow": torch.stack([torch.full((H, W), 2.0),
                                                                          torch.zeros(H, W)])[None]}


class _Stop(Exception):
    pass


def test_resume_continues_exactly(tmp_path) -> None:
    """4 steps in one go == a run stopped after step 3 resumed from its step-2 state.pth (weights, lr, AdamW)."""
    cfg = {"steps": 4, "iters": 1, "lr": 1e-3, "freeze_bn": False}
    torch.manual_seed(0)
    ref = get_model("raft")
    init = {k: v.clone() for k, v in ref.state_dict().items()}
    ref_log: dict = {}
    train_mod.train(ref, [_batch()], train_mod.TrainConfig(**cfg), callback=lambda s, m: ref_log.update({s: m}))

    def stop_at_3(step: int, m: dict) -> None:
        if step == 3:
            raise _Stop

    first = get_model("raft")
    first.load_state_dict(init)
    with pytest.raises(_Stop):
        train_mod.train(first, [_batch()], train_mod.TrainConfig(**cfg, save_dir=str(tmp_path / "a"), save_every=2),
                        callback=stop_at_3)
    state = torch.load(tmp_path / "a" / "state.pth", weights_only=True)
    assert state["step"] == 2
    resumed, log = get_model("raft"), {}
    train_mod.train(resumed, [_batch()], train_mod.TrainConfig(**cfg, save_dir=str(tmp_path / "b"), save_every=2),
                    callback=lambda s, m: log.update({s: m}), resume=tmp_path / "a" / "state.pth")
    assert sorted(log) == [3, 4]
    for s in (3, 4):
        assert log[s]["lr"] == ref_log[s]["lr"] and log[s]["loss"] == pytest.approx(ref_log[s]["loss"], rel=1e-5)
    for k, v in ref.state_dict().items():
        torch.testing.assert_close(resumed.state_dict()[k], v, rtol=1e-5, atol=1e-6, msg=k)
    assert torch.load(tmp_path / "b" / "state.pth", weights_only=True)["step"] == 4
    with pytest.raises(ValueError, match="step 4"):
        train_mod.train(get_model("raft"), [_batch()], train_mod.TrainConfig(**cfg), resume=tmp_path / "b" / "state.pth")
    with pytest.raises(ValueError, match="missing"):
        train_mod.train(get_model("raft"), [_batch()], train_mod.TrainConfig(**cfg), resume={"model": init})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), LOCAL_RANK=str(rank),
                      WORLD_SIZE=str(world))
    original = cli_train.train
    batches: list[torch.Tensor] = []

    def spy(net, loader, cfg, callback=None, **kwargs):
        assert isinstance(net, torch.nn.parallel.DistributedDataParallel)
        batches.extend(b["image1"].sum().reshape(1) for b in loader)
        model = original(net, loader, cfg, callback, **kwargs)
        torch.save({"state": train_mod._core(net).state_dict(), "batches": torch.cat(batches)},
                   os.path.join(out, f"rank{rank}.pth"))
        return model

    cli_train.train = spy
    cli_train.main([*_ARGS, "--steps", "2", "--num-workers", "0", "--save-dir", os.path.join(out, "ck")])


@pytest.mark.slow
def test_main_distributed_gloo_two_processes(tmp_path) -> None:
    """Two CPU processes as under ``torchrun --nproc_per_node=2``: sharded data, identical replicas."""
    torch.multiprocessing.spawn(_ddp_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pth", weights_only=True) for r in (0, 1))
    assert len(r0["batches"]) == len(r1["batches"]) == 4  # 8 pairs split over 2 ranks
    assert not torch.allclose(r0["batches"], r1["batches"])  # each rank saw its own shard
    for k, v in r0["state"].items():
        assert torch.equal(v, r1["state"][k]), k  # gradients were averaged: replicas stayed equal
    final = torch.load(tmp_path / "ck" / "final.pth", weights_only=True)  # written by rank 0 only
    assert all(torch.equal(final[k], v) for k, v in r0["state"].items())
    fresh = get_model("prior-raft").state_dict()
    assert final.keys() == fresh.keys()


def _state(model: str = "raft", step: object = 0) -> dict:
    return {"model": get_model(model).state_dict(), "optimizer": {}, "scheduler": {}, "scaler": {}, "step": step}


@pytest.mark.parametrize(("content", "why"), [(b"step,loss\n1,0.5\n", "a text file"), (b"", "an empty file"),
                                              (bytes(range(256)) * 8, "garbage")], ids=["text", "empty", "garbage"])
@pytest.mark.parametrize("option", ["--restore-ckpt", "--resume"])
def test_a_file_that_is_not_a_checkpoint_is_one_line_naming_it(tmp_path, capsys, content, why, option) -> None:
    """Regression: a text file gave 'IndexError: pop from empty list' (exit 1), an empty one EOFError(''),
    garbage torch's advice to re-run with weights_only=False."""
    bad = tmp_path / "notes.pth"
    bad.write_bytes(content)
    code = cli_train.main([*_ARGS, "--steps", "1", "--save-dir", str(tmp_path / "ck"), option, str(bad)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and f"{option} {bad} is not a PyTorch checkpoint" in err, err
    assert "weights_only" not in err and "Traceback" not in err
    assert not (tmp_path / "ck").exists()  # nothing left behind by a run that stopped before training


@pytest.mark.parametrize(("step", "expected"), [(-5, "at step -5"), ("abc", "must be an integer >= 0, got 'abc'"),
                                                (1.5, "must be an integer"), (3, "at step 3")])
def test_resume_rejects_a_state_whose_step_is_not_a_step_before_steps(tmp_path, capsys, step, expected) -> None:
    """Regression: a state at step -5 was accepted and wrote -4.pth ... 0.pth; 'abc' said 'invalid literal for int()'."""
    state = tmp_path / "state.pth"
    torch.save(_state(step=step), state)
    code = cli_train.main([*_ARGS, "--steps", "3", "--save-dir", str(tmp_path / "ck"), "--resume", str(state)])
    err = capsys.readouterr().err
    assert code == 2 and expected in err and err.count("\n") == 1, err
    assert not (tmp_path / "ck").exists()


def test_resume_of_another_models_state_says_it_does_not_fit_the_model(tmp_path, capsys) -> None:
    """Regression: a prior-raft state resumed with --model raft exited 1 with load_state_dict's RuntimeError."""
    state = tmp_path / "state.pth"
    torch.save(_state("prior-raft"), state)
    code = cli_train.main([*_ARGS, "--model", "raft", "--steps", "2", "--save-dir", str(tmp_path / "ck"),
                           "--resume", str(state)])
    err = capsys.readouterr().err
    assert code == 2 and f"--resume {state} does not fit --model raft" in err and err.count("\n") == 1, err


def test_interrupted_state_save_keeps_the_previous_state(tmp_path, monkeypatch) -> None:
    """Regression: Ctrl-C while state.pth was rewritten left a truncated zip in place of the good state."""
    save = tmp_path / "ck"
    cfg = train_mod.TrainConfig(steps=2, iters=1, save_dir=str(save), save_every=1, snapshots=False)
    real_save = torch.save
    calls = []

    def interrupted(obj, f, *args, **kwargs):
        calls.append(f)
        if len(calls) == 2:  # the second state: write half of it, then Ctrl-C
            real_save(obj, f, *args, **kwargs)
            with open(f, "r+b") as fh:
                fh.truncate(100)
            raise KeyboardInterrupt
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train_mod.train(get_model("raft"), [_batch()], cfg)
    monkeypatch.setattr(torch, "save", real_save)
    assert sorted(p.name for p in save.iterdir()) == ["state.pth"]  # no temporary file left
    assert torch.load(save / "state.pth", weights_only=True)["step"] == 1


def test_a_second_train_into_a_held_save_dir_fails_in_one_line(tmp_path, capsys) -> None:
    """Regression: two `train --save-dir D` at once overwrote each other's checkpoints without --force."""
    from spherekit._files import LOCK_NAME, claim_folder

    save = tmp_path / "ck"
    with claim_folder(save):
        code = cli_train.main([*_ARGS, "--steps", "1", "--save-dir", str(save), "--force"])
        err = capsys.readouterr().err
        assert code == 2 and f"{save} is being written by another run" in err and err.count("\n") == 1, err
        assert sorted(p.name for p in save.iterdir()) == [LOCK_NAME]

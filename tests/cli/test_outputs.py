"""Every writing command checks its outputs before any work: against each other, its inputs and existing files.

The audit gives each command an output that is another output or one of its inputs (exit 2, one
line naming both, nothing touched, even with --force), and an output that exists (refused without
--force); the unit tests pin `check_outputs` itself (spellings, links, folders, files in the way).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spherekit.cli import CLIError, check_output_folder, check_outputs
from spherekit.io import write_flow, write_kitti_flow

from .helpers import (
    assert_user_error,
    rotation_flow_field,
    run_cli,
    smooth_image,
    write_png,
)

H, W = 16, 32


def _snapshot(root: Path) -> dict[str, tuple[bytes, int] | None]:
    """Every path under `root`: files with their bytes and modification time, folders as None."""
    return {p.relative_to(root).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns) if p.is_file() else None
            for p in root.rglob("*")}


def _inputs(root: Path) -> None:
    """The inputs the cases read: two images, flows, a KITTI flow PNG, two folders of flows, a checkpoint."""
    write_png(root / "a.png", smooth_image(H, W))
    write_png(root / "b.png", smooth_image(H, W, seed=1))
    flow = rotation_flow_field(H, W)
    write_flow(root / "f.flo", flow)
    write_kitti_flow(root / "k.png", flow)
    for name in ("pred", "gt"):
        (root / name).mkdir()
        write_flow(root / name / "0000.flo", flow)
    (root / "in").mkdir()
    write_png(root / "in" / "x.png", smooth_image(H, W))
    (root / "a_file").write_text("not a folder")
    try:
        import torch

        from spherekit.flow import get_model

        torch.save(get_model("raft").state_dict(), root / "ck.pth")
    except ImportError:
        (root / "ck.pth").write_bytes(b"no torch here")
    (root / "ck.flo").write_bytes((root / "ck.pth").read_bytes())


TORCH = ("flow", "train", "evaluate")

#: (command line, fragments of the one-line error): an output that is another output or an input.
COLLISIONS: dict[str, tuple[list[str], tuple[str, ...]]] = {
    "demo --out is a file": (["demo", "--out", "a_file", "--size", "8"], ("--out must be a folder",)),
    "rotate OUT = IN": (["rotate", "a.png", "a.png", "--ortho", "--force"], ("OUT would overwrite the input IN",)),
    "rotate KITTI OUT = IN": (["rotate", "k.png", "k.png", "--ortho", "--force"],
                              ("OUT would overwrite the input IN",)),
    "rotate folder OUT = IN": (["rotate", "in", "in", "--ortho", "--force"], ("OUT and IN are the same folder",)),
    "rotate folder OUT inside IN": (["rotate", "in", "in/sub", "--ortho"], ("OUT in/sub is inside IN",)),
    "convert-flow OUT = IN": (["convert-flow", "f.flo", "f.flo", "--to", "ortho", "--force"],
                              ("OUT would overwrite the input IN",)),
    "convert-flow OUT = IN, spelled differently": (["convert-flow", "f.flo", "pred/../f.flo", "--to", "ortho",
                                                    "--force"], ("OUT would overwrite the input IN",)),
    "convert-flow folder OUT = IN": (["convert-flow", "pred", "pred", "--to", "ortho", "--force"],
                                     ("OUT and IN are the same folder",)),
    "eval --csv = PRED": (["eval", "f.flo", "pred/0000.flo", "--csv", "f.flo", "--force"],
                          ("--csv would overwrite the input PRED",)),
    "eval --csv = a GT file": (["eval", "pred", "gt", "--csv", "gt/0000.flo", "--force"],
                               ("--csv would overwrite the input GT",)),
    "viz OUT = --error-out": (["viz", "f.flo", "v.png", "--gt", "f.flo", "--error-out", "v.png"],
                              ("OUT and --error-out are the same file",)),
    "viz OUT = FLOW": (["viz", "k.png", "k.png", "--force"], ("OUT would overwrite the input FLOW",)),
    "viz --error-out = --gt": (["viz", "f.flo", "v.png", "--gt", "k.png", "--error-out", "k.png", "--force"],
                               ("--error-out would overwrite the input --gt",)),
    "flow OUT = --orthogonal": (["flow", "a.png", "b.png", "o.flo", "--model", "prior-raft", "--orthogonal", "o.flo"],
                                ("OUT and --orthogonal are the same file",)),
    "flow --png = IMAGE1": (["flow", "a.png", "b.png", "o.flo", "--png", "a.png", "--force"],
                            ("--png would overwrite the input IMAGE1",)),
    "flow OUT = --checkpoint": (["flow", "a.png", "b.png", "ck.flo", "--checkpoint", "ck.flo", "--force"],
                                ("OUT would overwrite the input --checkpoint",)),
    "train --csv = --restore-ckpt": (["train", "--dataset", "synthetic", "--size", "64", "--save-dir", "run",
                                      "--restore-ckpt", "ck.pth", "--csv", "ck.pth", "--model", "raft", "--force"],
                                     ("--csv would overwrite the input --restore-ckpt",)),
    "train --csv = a checkpoint": (["train", "--dataset", "synthetic", "--size", "64", "--save-dir", "run",
                                    "--csv", "run/final.pth"], ("--save-dir and --csv are the same file",)),
    "train --save-dir is a file": (["train", "--dataset", "synthetic", "--size", "64", "--save-dir", "a_file"],
                                   ("--save-dir must be a folder",)),
    "evaluate --json = --csv": (["evaluate", "--checkpoint", "ck.pth", "--dataset", "synthetic", "--json", "m.txt",
                                 "--csv", "m.txt"], ("--json and --csv are the same file",)),
    "evaluate --json = --checkpoint": (["evaluate", "--checkpoint", "ck.pth", "--dataset", "synthetic", "--json",
                                        "ck.pth", "--force"], ("--json would overwrite the input --checkpoint",)),
    "make-dataset ROOT is a file": (["make-dataset", "a_file", "--height", "8"], ("ROOT must be a folder",)),
}

#: (command line, existing output it must not replace without --force).
EXISTING: dict[str, tuple[list[str], str]] = {
    "demo": (["demo", "--out", "out", "--size", "8"], "out/flow.flo"),
    "rotate": (["rotate", "a.png", "o.png", "--ortho"], "o.png"),
    "rotate folder": (["rotate", "in", "out", "--ortho"], "out/x.png"),
    "convert-flow": (["convert-flow", "f.flo", "o.flo", "--to", "ortho"], "o.flo"),
    "eval --csv": (["eval", "pred", "gt", "--csv", "rows.csv"], "rows.csv"),
    "viz error map": (["viz", "f.flo", "v.png", "--gt", "f.flo"], "v_error.png"),
    "flow --png": (["flow", "a.png", "b.png", "o.flo", "--png", "o.png"], "o.png"),
    "train": (["train", "--dataset", "synthetic", "--size", "64", "--save-dir", "run"], "run/state.pth"),
    "evaluate --csv": (["evaluate", "--checkpoint", "ck.pth", "--dataset", "synthetic", "--csv", "rows.csv"],
                       "rows.csv"),
    "make-dataset": (["make-dataset", "data", "--sequences", "1", "--frames", "2", "--height", "8"],
                     "data/Flow360/train/synthetic/flow/000/000000.flo"),
}


def _needs(command: str) -> None:
    if command in TORCH:
        pytest.importorskip("torch")


@pytest.mark.parametrize("case", list(COLLISIONS))
def test_colliding_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch, case):
    argv, fragments = COLLISIONS[case]
    _needs(argv[0])
    _inputs(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    code, out, err = run_cli(capsys, *argv)
    assert_user_error(code, err, *fragments)
    assert out == ""
    assert _snapshot(tmp_path) == before  # nothing written, replaced or created


@pytest.mark.parametrize("case", list(EXISTING))
def test_existing_outputs_need_force(tmp_path, capsys, monkeypatch, case):
    argv, existing = EXISTING[case]
    _needs(argv[0])
    _inputs(tmp_path)
    monkeypatch.chdir(tmp_path)
    target = tmp_path / existing
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"keep me")
    before = _snapshot(tmp_path)
    code, _, err = run_cli(capsys, *argv)
    assert_user_error(code, err, Path(existing).as_posix(), "already exists", "--force")
    assert _snapshot(tmp_path) == before


def test_every_writing_command_is_audited():
    """A new writing command must join the audit (its outputs against each other, its inputs, existing files)."""
    from spherekit.cli import MODEL_COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    commands = set(sub.choices) | set(MODEL_COMMANDS)
    audited = {argv[0] for argv, _ in COLLISIONS.values()}
    assert commands == audited
    assert {argv[0] for argv, _ in EXISTING.values()} == commands


# ---------------------------------------------------------------- check_outputs itself


def test_same_file_by_link_or_spelling(tmp_path):
    (tmp_path / "a.flo").write_bytes(b"x")
    os.link(tmp_path / "a.flo", tmp_path / "hard.flo")
    (tmp_path / "soft.flo").symlink_to(tmp_path / "a.flo")
    (tmp_path / "sub").mkdir()
    for other in ("hard.flo", "soft.flo", "sub/../a.flo", "./a.flo"):
        with pytest.raises(CLIError, match="OUT would overwrite the input IN"):
            check_outputs({"OUT": tmp_path / other}, inputs={"IN": tmp_path / "a.flo"}, force=True)
    with pytest.raises(CLIError, match="OUT and --png are the same file"):
        check_outputs({"OUT": tmp_path / "new.png", "--png": tmp_path / "sub" / ".." / "new.png"})
    with pytest.raises(CLIError, match="two OUT files are the same file"):
        check_outputs([("OUT", tmp_path / "n.flo"), ("OUT", tmp_path / "./n.flo")])
    assert not (tmp_path / "new.png").exists()


def test_existing_folders_and_files_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    with pytest.raises(CLIError, match="OUT .* is a folder"):
        check_outputs({"OUT": tmp_path / "d"}, force=True)
    with pytest.raises(CLIError, match="f is a file, not a folder"):
        check_outputs({"OUT": tmp_path / "f" / "x" / "o.flo"}, force=True)
    with pytest.raises(CLIError, match="--out must be a folder"):
        check_output_folder("--out", tmp_path / "f")
    with pytest.raises(CLIError, match="cannot be created: .*f is a file"):
        check_output_folder("--out", tmp_path / "f" / "sub")
    assert check_output_folder("--out", tmp_path / "new" / "sub") == tmp_path / "new" / "sub"
    assert not (tmp_path / "new").exists()


def test_force_and_may_exist(tmp_path):
    (tmp_path / "o.flo").write_text("x")
    (tmp_path / "log.csv").write_text("x")
    with pytest.raises(CLIError, match=r"OUT .*o\.flo already exists; pass --force"):
        check_outputs({"OUT": tmp_path / "o.flo"})
    assert check_outputs({"OUT": tmp_path / "o.flo"}, force=True) == [tmp_path / "o.flo"]
    # a log that is appended to may exist, but is still no other output and no input
    assert check_outputs({"OUT": tmp_path / "new.flo"}, may_exist={"--csv": tmp_path / "log.csv"}) == \
        [tmp_path / "new.flo"]
    with pytest.raises(CLIError, match="OUT and --csv are the same file"):
        check_outputs({"OUT": tmp_path / "log.csv"}, may_exist={"--csv": tmp_path / "log.csv"}, force=True)
    with pytest.raises(CLIError, match="--csv would overwrite the input IN"):
        check_outputs({}, may_exist={"--csv": tmp_path / "log.csv"}, inputs={"IN": tmp_path / "log.csv"})
    with pytest.raises(CLIError, match=r"\(and 1 more\)"):
        check_outputs([("OUT", tmp_path / "o.flo"), ("OUT", tmp_path / "log.csv")])


def test_none_paths_are_skipped(tmp_path):
    assert check_outputs({"OUT": tmp_path / "o.flo", "--png": None}, inputs={"--gt": None}) == [tmp_path / "o.flo"]


"""``--resume``: honoured and refused changes, another model shape, a full disk, stale temporary files and
resuming a finished run."""

from __future__ import annotations

import csv
import errno
import random
import shutil
from pathlib import Path

import pytest
import torch

import kornia_selc.train.checkpoint as checkpoint_module
from kornia_selc import SELCDescriptor, WeightsError
from kornia_selc.cli import main
from kornia_selc.train import latest_checkpoint, load_checkpoint, load_config, train
from kornia_selc.train.checkpoint import CheckpointWriteError, save_checkpoint
from kornia_selc.train.resume import ResumeError

TINY = dict(
    num_sequences=2, sequence_length=8, clip_length=4, image_height=96, image_width=128, max_points=12,
    min_distance=8, patch_size=32, max_offset=5.0, num_frames=3, batch_size=1, log_every=1, progress=False,
    pair_gap_max=2, stage1_steps=4, checkpoint_every=2,
)  # fmt: skip


def _cfg(out: Path, **kw):
    return load_config(None, out_dir=str(out), **{**TINY, **kw})


def _snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "run"
    train(_cfg(out))
    return out


@pytest.fixture()
def run4(finished: Path, tmp_path: Path) -> Path:
    """A copy of a finished 4-step run (checkpoints at steps 2 and 4) whose config names the copy."""
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def test_changed_lr_and_weight_decay_are_honoured(run4: Path) -> None:
    (run4 / "checkpoint_0000004.pt").unlink()  # resume from step 2
    result = train(_cfg(run4, lr=1e-3, weight_decay=1e-4), resume=True)
    assert result.step == 4 and result.resumed_from.name == "checkpoint_0000002.pt"
    assert result.changes == {"lr": (2e-4, 1e-3), "weight_decay": (0.0, 1e-4)}
    groups = load_checkpoint(run4 / "checkpoint_0000004.pt")["optimizer"]["param_groups"]
    assert [(g["lr"], g["weight_decay"]) for g in groups] == [(1e-3, 1e-4)]
    with (run4 / "log.csv").open() as fh:
        lrs = {int(r["step"]): float(r["lr"]) for r in csv.DictReader(fh)}
    assert lrs == {1: 2e-4, 2: 2e-4, 3: 1e-3, 4: 1e-3}
    saved = (run4 / "config.toml").read_text()
    assert "# resumed at step 2 from checkpoint_0000002.pt: lr 0.0002 -> 0.001, weight_decay 0.0 -> 0.0001" in saved
    assert load_config(run4 / "config.toml").lr == 1e-3
    assert any("lr 0.0002 -> 0.001" in note for note in result.notes)


@pytest.mark.parametrize(
    ("setting", "value", "old"),
    [("batch_size", 2, 1), ("seed", 7, 0), ("patch_size", 48, 32), ("max_offset", 3.0, 5.0)],
)
def test_changes_that_would_mix_two_runs_are_refused(run4: Path, setting: str, value, old) -> None:
    (run4 / "checkpoint_0000004.pt").unlink()
    before = _snapshot(run4)
    with pytest.raises(ResumeError, match=f"checkpoint_0000002.pt: {setting} was {old!r} and is now {value!r}") as info:
        train(_cfg(run4, stage1_steps=6, **{setting: value}), resume=True)
    assert info.value.refused == {setting: (old, value)}
    assert _snapshot(run4) == before  # nothing was rewritten


def test_step_counts_may_grow_but_not_rewrite_the_past(run4: Path) -> None:
    with pytest.raises(ResumeError, match="stage1_steps was 4 and is now 3.*ends at step 3") as info:
        train(_cfg(run4, stage1_steps=3), resume=True)
    assert info.value.refused == {"stage1_steps": (4, 3)}
    result = train(_cfg(run4, stage2_steps=2), resume=True)  # a stage 2 after the finished stage 1
    assert result.step == 6 and not result.already_finished
    assert result.changes == {"stage2_steps": (0, 2)}
    assert latest_checkpoint(run4).name == "checkpoint_0000006.pt"


def test_resume_onto_another_model_shape_names_the_file(run4: Path) -> None:
    with pytest.raises(ResumeError, match="checkpoint_0000004.pt: descriptor_dim was 32 and is now 16"):
        train(_cfg(run4, descriptor_dim=16, stage1_steps=6), resume=True)
    # a checkpoint without its training configuration: the model check still names the file
    path = run4 / "checkpoint_0000004.pt"
    payload = torch.load(path, weights_only=True)
    del payload["train_config"]
    save_checkpoint(path, payload)
    with pytest.raises(
        WeightsError, match=r"checkpoint_0000004.pt: it holds SELCDescriptor\(in_channels=1, descriptor_dim=32"
    ) as info:
        train(_cfg(run4, descriptor_dim=16, stage1_steps=6), resume=True)
    assert "size mismatch" not in str(info.value)


def _filling_disk(after_bytes: int):
    """A torch.save that writes ``after_bytes`` bytes and then fails as a full disk does."""

    def save(obj, f, *args, **kwargs) -> None:
        f.write(b"\0" * after_bytes)  # the writers hand torch.save an open file
        raise OSError(errno.ENOSPC, "No space left on device", f.name)

    return save


def test_full_disk_leaves_no_partial_file_and_the_old_checkpoint(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "checkpoint_0000001.pt"
    save_checkpoint(path, {"model": {}, "step": 1})
    before = path.read_bytes()
    monkeypatch.setattr(checkpoint_module.torch, "save", _filling_disk(4096))
    with pytest.raises(CheckpointWriteError, match=r"checkpoint_0000001.pt \(.* free on its disk\).*No space left"):
        save_checkpoint(path, {"model": {}, "step": 2})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint_0000001.pt"]
    assert path.read_bytes() == before


def test_full_disk_during_training_then_resume_loses_nothing(
    finished: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    reference = SELCDescriptor.from_file(finished / "weights.pt").state_dict()  # the same run, uninterrupted
    real_save = torch.save
    calls = {"n": 0}

    def second_checkpoint_fails(obj, f, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            return _filling_disk(1000)(obj, f)
        return real_save(obj, f, *args, **kwargs)

    out = tmp_path / "cut"
    monkeypatch.setattr(checkpoint_module.torch, "save", second_checkpoint_fails)
    args = ["train", "--out-dir", str(out), *(f"--{k.replace('_', '-')}={v}" for k, v in TINY.items())]
    assert main(args) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "checkpoint_0000004.pt" in err and "No space left on device" in err
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint_0000002.pt", "config.toml", "log.csv"]
    monkeypatch.setattr(checkpoint_module.torch, "save", real_save)
    resumed = train(_cfg(out), resume=True)
    state = SELCDescriptor.from_file(resumed.weights).state_dict()
    for key, value in reference.items():
        torch.testing.assert_close(state[key], value, rtol=1e-5, atol=1e-6, msg=key)


def test_stale_temporary_files_are_removed_on_resume(run4: Path) -> None:
    (run4 / "checkpoint_0000004.pt").unlink()
    stale = [".checkpoint_0000004.pt.k2j3h.tmp.pt", ".checkpoint_0000004.pt.4242.tmp", ".log.csv.x1.tmp.csv"]
    for name in stale:
        (run4 / name).write_bytes(b"partial")
    keep = run4 / "notes.txt"
    keep.write_text("mine")
    result = train(_cfg(run4), resume=True)
    assert not any((run4 / name).exists() for name in stale) and keep.read_text() == "mine"
    assert any("removed 3 temporary file(s)" in note for note in result.notes)


def test_resuming_a_finished_run_rewrites_nothing(run4: Path, capsys) -> None:
    before = _snapshot(run4)
    result = train(_cfg(run4), resume=True)
    assert result.already_finished and result.step == 4
    assert result.checkpoint == run4 / "checkpoint_0000004.pt"
    assert _snapshot(run4) == before
    args = ["train", "--out-dir", str(run4), "--resume", *(f"--{k.replace('_', '-')}={v}" for k, v in TINY.items())]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "already finished at step 4 of 4" in captured.err and "already_finished=true" in captured.out
    assert _snapshot(run4) == before
    # a run killed after its last checkpoint but before weights.pt: only weights.pt is written
    (run4 / "weights.pt").unlink()
    result = train(_cfg(run4), resume=True)
    assert result.already_finished and (run4 / "weights.pt").is_file()
    after = _snapshot(run4)
    assert {k: v for k, v in after.items() if k != "weights.pt"} == {
        k: v for k, v in before.items() if k != "weights.pt"
    }
    assert latest_checkpoint(run4).name == "checkpoint_0000004.pt"


def test_resume_reads_the_runs_own_config(run4: Path, capsys) -> None:
    # no recipe, no flags: the run's config.toml (which names the folder the run was copied from)
    assert main(["train", "--out-dir", str(run4), "--resume"]) == 0
    assert "already finished at step 4 of 4" in capsys.readouterr().err
    with pytest.raises(ResumeError, match=f"--resume --out-dir {run4}` without --config reads its config.toml"):
        train(_cfg(run4, seed=3, stage1_steps=6), resume=True)


def test_two_identical_runs_write_identical_files(tmp_path: Path) -> None:
    threads = torch.get_num_threads()
    try:
        runs = []
        for name in ("a", "b"):
            random.random()  # whatever the process drew before does not reach the checkpoints
            runs.append(train(_cfg(tmp_path / name, threads=1)).out_dir)
    finally:
        torch.set_num_threads(threads)
    names = ["checkpoint_0000002.pt", "checkpoint_0000004.pt", "weights.pt"]
    for name in names:
        assert (runs[0] / name).read_bytes() == (runs[1] / name).read_bytes(), name
    assert load_checkpoint(runs[0] / names[0])["format_version"] == 1


def test_checkpoint_format_version(run4: Path) -> None:
    path = run4 / "checkpoint_0000004.pt"
    payload = torch.load(path, weights_only=True)
    del payload["format_version"]  # written before the version existed: read as version 1
    torch.save(payload, path)
    assert load_checkpoint(path)["step"] == 4
    torch.save({**payload, "format_version": 2}, path)
    with pytest.raises(WeightsError, match="checkpoint_0000004.pt has format version 2; .* reads versions 1 to 1"):
        train(_cfg(run4), resume=True)


def test_a_kill_before_the_plot_leaves_no_weights_and_resume_writes_both(tmp_path: Path, monkeypatch, capsys) -> None:
    import kornia_selc.train.trainer as trainer_module

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "run"
    monkeypatch.setattr(trainer_module, "plot_loss_curve", killed)
    with pytest.raises(KeyboardInterrupt):
        train(_cfg(out))
    assert not (out / "weights.pt").exists() and not (out / "loss_curve.png").exists()
    monkeypatch.undo()
    result = train(_cfg(out), resume=True)
    assert result.already_finished and (out / "weights.pt").is_file() and (out / "loss_curve.png").is_file()
    assert "wrote the missing loss_curve.png from log.csv" in result.notes
    (out / "loss_curve.png").unlink()  # and a kill after weights.pt (as earlier versions wrote them)
    result = train(_cfg(out), resume=True)
    assert (out / "loss_curve.png").is_file() and "wrote the missing loss_curve.png from log.csv" in result.notes


def test_checkpoint_with_a_bad_step_or_nan_weights_is_refused(tmp_path: Path) -> None:
    net = SELCDescriptor()
    model = {"config": net.config, "state_dict": net.state_dict()}
    path = save_checkpoint(tmp_path / "step.pt", {"model": model, "step": -5})
    with pytest.raises(WeightsError, match="step.pt.*step -5"):
        load_checkpoint(path)
    with torch.no_grad():
        net.heads[0].weight[0, 0] = float("nan")
    model = {"config": net.config, "state_dict": net.state_dict()}
    path = save_checkpoint(tmp_path / "nan.pt", {"model": model, "step": 3})
    with pytest.raises(WeightsError, match="nan.pt.*NaN or infinite weights in heads.0.weight"):
        load_checkpoint(path)

import csv
import shutil
import subprocess
import sys

import pytest
import torch

import kornia_selc.train.trainer as trainer_mod
from kornia_selc import SELCDescriptor
from kornia_selc.train import TrainConfig, latest_checkpoint, load_config, train
from kornia_selc.train.samples import TrainingSamples

TINY = dict(
    num_sequences=2, sequence_length=8, clip_length=4, image_height=96, image_width=128, max_points=12,
    min_distance=8, patch_size=32, max_offset=5.0, num_frames=3, batch_size=1, log_every=1, progress=False,
    pair_gap_max=2,
)  # fmt: skip


def _cfg(tmp_path, name: str, **kw) -> TrainConfig:
    return load_config(None, out_dir=str(tmp_path / name), **{**TINY, **kw})


def test_samples_are_deterministic_and_shaped(tmp_path) -> None:
    cfg = _cfg(tmp_path, "s")
    samples = TrainingSamples(cfg, stage=2)
    a, b = samples.get(1, epoch=3), samples.get(1, epoch=3)
    torch.testing.assert_close(a["pairs"]["patches_a"], b["pairs"]["patches_a"])
    n = a["pairs"]["points_a"].shape[0]
    assert n > 0 and a["pairs"]["patches_a"].shape == (n, cfg.num_offsets, 1, 32, 32)
    assert a["sequences"]["patches"].shape[1:] == (3, 1, 32, 32)
    other = samples.get(1, epoch=4)
    assert not torch.equal(other["pairs"]["patches_a"][:1], a["pairs"]["patches_a"][:1])


def test_thirty_steps_lower_the_loss(tmp_path) -> None:
    cfg = _cfg(tmp_path, "fit", stage1_steps=30, lr=3e-3, checkpoint_every=100)
    result = train(cfg)
    assert result.step == 30
    with (tmp_path / "fit" / "log.csv").open() as fh:
        losses = [float(r["loss"]) for r in csv.DictReader(fh)]
    assert len(losses) == 30
    first, last = sum(losses[:6]) / 6, sum(losses[-6:]) / 6
    assert last < 0.8 * first, (first, last)
    model = SELCDescriptor.from_file(result.weights)
    assert model(torch.rand(2, 1, 32, 32)).shape == (2, 32, 32, 32)
    assert (tmp_path / "fit" / "loss_curve.png").stat().st_size > 1000
    assert load_config(tmp_path / "fit" / "config.toml") == cfg


def test_stopped_and_resumed_run_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    full = train(_cfg(tmp_path, "full", stage1_steps=5, stage2_steps=3, checkpoint_every=4))
    reference = SELCDescriptor.from_file(full.weights).state_dict()

    calls = {"n": 0}
    original = trainer_mod._step_loss

    def crashing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 7:  # after the checkpoint at step 4, during stage 2
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    cfg = _cfg(tmp_path, "cut", stage1_steps=5, stage2_steps=3, checkpoint_every=4)
    monkeypatch.setattr(trainer_mod, "_step_loss", crashing)
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    monkeypatch.setattr(trainer_mod, "_step_loss", original)
    assert latest_checkpoint(cfg.out_dir).name == "checkpoint_0000004.pt"
    resumed = train(cfg, resume=True)
    assert resumed.step == full.step == 8
    state = SELCDescriptor.from_file(resumed.weights).state_dict()
    for key, value in reference.items():
        torch.testing.assert_close(state[key], value, rtol=1e-5, atol=1e-6, msg=key)
    with (tmp_path / "cut" / "log.csv").open() as fh:
        steps = [int(r["step"]) for r in csv.DictReader(fh)]
    assert steps == list(range(1, 9))


@pytest.mark.skipif(shutil.which("torchrun") is None, reason="torchrun not on PATH")
def test_two_process_gloo_ddp(tmp_path) -> None:
    out = tmp_path / "ddp"
    args = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
        "-m", "kornia_selc", "train", f"--out-dir={out}", "--stage1-steps=3", "--checkpoint-every=3",
        "--num-sequences=4", "--threads=1", *args,
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in out.glob("checkpoint_*.pt")) == ["checkpoint_0000003.pt"]
    assert (out / "weights.pt").exists()
    assert proc.stdout.count("weights=") == 1  # only rank 0 reports

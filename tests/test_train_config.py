import argparse

import pytest
import torch

from kornia_selc import ValueRangeError, WeightsError
from kornia_selc.train.checkpoint import (
    capture_rng_state,
    latest_checkpoint,
    load_checkpoint,
    prune_checkpoints,
    restore_rng_state,
    save_checkpoint,
)
from kornia_selc.train.config import TrainConfig, add_config_arguments, config_from_args, load_config, save_config
from kornia_selc.train.log import CSVLogger, plot_loss_curve


def test_recipe_overrides_and_roundtrip(tmp_path) -> None:
    recipe = tmp_path / "r.toml"
    recipe.write_text('[run]\nseed = 3\nout_dir = "x"\n[optim]\nlr = 1e-3\nchannels = [2, 4, 8, 8]\n')
    cfg = load_config(recipe, lr="5e-4", progress="false")
    assert cfg.seed == 3 and cfg.lr == 5e-4 and cfg.channels == [2, 4, 8, 8] and cfg.progress is False
    saved = save_config(cfg, tmp_path / "out" / "config.toml")
    assert load_config(saved) == cfg


def test_cli_flags_cover_every_field(tmp_path) -> None:
    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    args = parser.parse_args(["--stage1-steps", "7", "--batch-size", "3", "--photometric-augment", "no"])
    cfg = config_from_args(args)
    assert cfg.stage1_steps == 7 and cfg.batch_size == 3 and cfg.photometric_augment is False
    assert cfg.lr == TrainConfig().lr


def test_bad_configs(tmp_path) -> None:
    with pytest.raises(ValueRangeError, match="unknown config keys"):
        load_config(None, learning_rate=1.0)
    with pytest.raises(ValueRangeError, match="lr"):
        load_config(None, lr=0.0)
    with pytest.raises(ValueRangeError, match="progress"):
        load_config(None, progress="maybe")
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        load_config(tmp_path / "missing.toml")


def test_checkpoint_roundtrip_latest_and_prune(tmp_path) -> None:
    torch.manual_seed(1)
    state = capture_rng_state()
    expected = torch.rand(3)
    for step in (5, 10, 20):
        save_checkpoint(tmp_path / f"checkpoint_{step:07d}.pt", {"model": {}, "step": step, "rng": state})
    assert latest_checkpoint(tmp_path).name == "checkpoint_0000020.pt"
    ckpt = load_checkpoint(latest_checkpoint(tmp_path))
    restore_rng_state(ckpt["rng"])
    torch.testing.assert_close(torch.rand(3), expected)
    prune_checkpoints(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.glob("checkpoint_*.pt")) == [
        "checkpoint_0000010.pt",
        "checkpoint_0000020.pt",
    ]
    assert not list(tmp_path.glob("*.tmp"))
    assert latest_checkpoint(tmp_path / "none") is None


def test_corrupt_checkpoint_error_names_file(tmp_path) -> None:
    path = tmp_path / "checkpoint_0000001.pt"
    save_checkpoint(path, {"model": {}, "step": 1})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(WeightsError, match="checkpoint_0000001.pt"):
        load_checkpoint(path)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(1)}, other)
    with pytest.raises(WeightsError, match="lacks"):
        load_checkpoint(other)


def test_csv_logger_resume_drops_later_rows_and_plot(tmp_path) -> None:
    log = CSVLogger(tmp_path / "log.csv")
    for step in range(1, 6):
        log.log({"step": step, "loss": 1.0 / step, "loss_rp": 0.5 / step})
    resumed = CSVLogger(tmp_path / "log.csv", resume_step=3)
    resumed.log({"step": 4, "loss": 0.2, "loss_rp": 0.1})
    lines = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert [line.split(",")[0] for line in lines] == ["step", "1", "2", "3", "4"]
    png = plot_loss_curve(tmp_path / "log.csv", tmp_path / "curve.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_csv_logger_resume_adds_new_columns(tmp_path) -> None:
    log = CSVLogger(tmp_path / "log.csv")  # a log written before the lr column existed
    for step in range(1, 4):
        log.log({"step": step, "loss": 1.0})
    resumed = CSVLogger(tmp_path / "log.csv", resume_step=2, fields=["step", "lr", "loss"])
    resumed.log({"step": 3, "lr": 0.001, "loss": 0.5})
    lines = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert lines == ["step,loss,lr", "1,1.0,", "2,1.0,", "3,0.5,0.001"]


def test_values_no_training_can_use_are_refused() -> None:
    with pytest.raises(ValueRangeError, match=r"lr must be <= 1.0, got 10000.0"):
        load_config(None, lr="1e4")
    with pytest.raises(ValueRangeError, match="descriptor_dim must be a multiple of 4"):
        load_config(None, descriptor_dim=6)

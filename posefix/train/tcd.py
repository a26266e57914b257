"""Train TCD: the short-term block (a Repairer over 50 + 5 frames, the 5 always hidden), then the
long-term block (a Refiner over 50 + 25 frames reading short-term forecasts), then join them."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, Field, PositiveFloat, PositiveInt

from posefix.models.refiner import Refiner
from posefix.models.repairer import Repairer
from posefix.models.tcd import TCD, TCDConfig
from posefix.train.refiner import TrainRefinerConfig, train_refiner
from posefix.train.repairer import TrainConfig, train_repairer

SHORT_FRAMES = 5  # 20% of the 25-frame horizon
# The short-term block's first guess continues the last observed step, decaying by this factor per
# frame: the lowest 5-frame error of the decays tried (0.5-1.0, and holding still) on train windows.
SHORT_DECAY = 0.8


class TrainTCDConfig(BaseModel):
    data: str | None = None
    out: str = "runs/tcd"
    short: str | None = Field(None, description="an already trained short-term block (folder); trained first when absent")
    long: str | None = Field(None, description="an already trained long-term block (folder); trained when absent")
    skeleton: str = Field("cmu25", description="the skeleton both blocks are trained for; it picks the data set")
    init: str = Field("cmu25-repairer", description="the Repairer both blocks start from")
    short_iterations: PositiveInt = 3000
    long_iterations: PositiveInt = 3000
    lr: PositiveFloat = 5e-4
    batch_size: PositiveInt = 32
    stride: PositiveInt = 2
    phases: list[float] = [0.0, 0.2, 0.4, 0.6, 0.8]
    seed: int = 0
    device: str = "cpu"
    threads: PositiveInt | None = None


def train_tcd(config: TrainTCDConfig, *, resume: bool = False, progress: bool = True) -> Path:
    out = Path(config.out)
    short_path = Path(config.short) if config.short else train_repairer(TrainConfig(
        data=config.data, skeleton=config.skeleton, out=str(out / "short"), window=50 + SHORT_FRAMES, future_frames=SHORT_FRAMES,
        future_decay=SHORT_DECAY, init=config.init,
        iterations=config.short_iterations, lr=config.lr, batch_size=config.batch_size, stride=config.stride,
        phases=config.phases, seed=config.seed, device=config.device, threads=config.threads,
    ), resume=resume, progress=progress)
    long_path = Path(config.long) if config.long else train_refiner(TrainRefinerConfig(
        data=config.data, skeleton=config.skeleton, out=str(out / "long"), forecasts=["short-term"], init=config.init, strengths=[],
        iterations=config.long_iterations, lr=config.lr, batch_size=config.batch_size, stride=config.stride,
        phases=config.phases, seed=config.seed, device=config.device, threads=config.threads,
    ), resume=resume, progress=progress)
    short, long = Repairer.from_pretrained(short_path), Refiner.from_pretrained(long_path)
    if short.config.future_frames != SHORT_FRAMES:
        raise ValueError(f"{short_path} was not trained as a short-term block (future_frames {short.config.future_frames})")
    model = TCD(TCDConfig(skeleton=config.skeleton, short_frames=SHORT_FRAMES, short=short.config, long=long.config, training={
        "short": short.config.training, "long": long.config.training,
        "wall_time_s": round(short.config.training.get("wall_time_s", 0) + long.config.training.get("wall_time_s", 0), 1),
    }), network=None)
    model.short.network.load_state_dict(short.network.state_dict())
    model.long.network.load_state_dict(long.network.state_dict())
    return model.save_pretrained(out / "final")

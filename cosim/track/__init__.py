"""Track: rail irregularity profiles and their spectra, prescribed train motion."""

from cosim.track.errors import IrregularityError, MotionError, TrackError
from cosim.track.irregularity import (
    CosineWave,
    GriddedProfile,
    Irregularity,
    NoIrregularity,
    bump,
    random_profile,
)
from cosim.track.measured import read_profile_csv
from cosim.track.motion import (
    MOTIONS,
    Braking,
    ConstantSpeed,
    TrainMotion,
    end_time,
    last_axle_leaves,
)
from cosim.track.psd import (
    PSD_NAMES,
    FraPSD,
    GermanPSD,
    IrregularityPSD,
    estimate_psd,
    psd_by_name,
)

__all__ = [
    "MOTIONS",
    "PSD_NAMES",
    "Braking",
    "ConstantSpeed",
    "CosineWave",
    "FraPSD",
    "GermanPSD",
    "GriddedProfile",
    "Irregularity",
    "IrregularityError",
    "IrregularityPSD",
    "MotionError",
    "NoIrregularity",
    "TrackError",
    "TrainMotion",
    "bump",
    "end_time",
    "estimate_psd",
    "last_axle_leaves",
    "psd_by_name",
    "random_profile",
    "read_profile_csv",
]

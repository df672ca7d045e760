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
from cosim.track.psd import (
    PSD_NAMES,
    FraPSD,
    GermanPSD,
    IrregularityPSD,
    estimate_psd,
    psd_by_name,
)

__all__ = [
    "PSD_NAMES",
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
    "bump",
    "estimate_psd",
    "psd_by_name",
    "random_profile",
    "read_profile_csv",
]

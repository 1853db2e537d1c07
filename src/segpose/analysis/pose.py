"""Per-frame error of an estimated bone pose against the true bone pose."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..data import PoseSeries, unit_scale
from ..errors import DataError
from ..geometry import rotation_distance


def pose_errors(true: PoseSeries, est: PoseSeries) -> pd.DataFrame:
    """Compute the orientation and position error of an estimated bone pose, frame by frame.

    Parameters
    ----------
    true : PoseSeries
        The true bone pose in the lab (bone-to-lab rotation, bone origin).
    est : PoseSeries
        The estimated bone pose in the lab, the same frames (e.g. from
        :func:`segpose.kinematics.bone_pose`); its units may differ from the truth's.

    Returns
    -------
    pandas.DataFrame
        Columns ``time_s`` (the truth's frame times), ``orientation_err_deg`` (geodesic
        angle of R_true R_estᵀ, 0..180°) and ``position_err_mm`` (Euclidean distance
        of the origins, in mm whatever the inputs' units); NaN where either pose is
        undefined.

    Raises
    ------
    DataError
        If the two series have different numbers of frames.
    """
    if true.n_frames != est.n_frames:
        raise DataError(
            f"the estimated pose has {est.n_frames} frames, the true pose {true.n_frames}"
        )
    ok = true.valid & est.valid
    with np.errstate(invalid="ignore"):
        ang = np.degrees(rotation_distance(true.rotations, est.rotations))
        d = true.translations * unit_scale(true.units, "mm") - est.translations * unit_scale(
            est.units, "mm"
        )
        dist = np.sqrt(np.einsum("ti,ti->t", d, d))
    return pd.DataFrame(
        {
            "time_s": true.time,
            "orientation_err_deg": np.where(ok, ang, np.nan),
            "position_err_mm": np.where(ok, dist, np.nan),
        }
    )

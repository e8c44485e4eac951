"""Position noise: the AF window error is proportional to the noise, with the gain the geometry predicts."""

import numpy as np
import pytest

from af_frame import frame_windows
from af_frame.synthetic import reach_trajectory

OBJ = np.array([0.47, 0.0, 1.08])
DT = 1 / 16
NOISE_M = (0.5e-3, 1e-3, 2e-3, 3e-3)
DRAWS = 300


def rms_window_errors(hand, sigma, rng):
    """RMS over draws and window samples of the AF and EF window error (m) with isotropic Gaussian noise of
    ``sigma`` metres per coordinate on every hand sample and on the object position."""
    clean = frame_windows(hand, OBJ, DT)
    af, ef = [], []
    for _ in range(DRAWS):
        noisy = frame_windows(hand + rng.normal(0.0, sigma, hand.shape), OBJ + rng.normal(0.0, sigma, 3), DT)
        assert noisy.af.entry_index == clean.af.entry_index  # the reach has centimetres of margin at the boundary
        af.append(np.sum((noisy.af.points - clean.af.points) ** 2, axis=1))
        ef.append(np.sum((noisy.ef.points - clean.ef.points) ** 2, axis=1))
    return float(np.sqrt(np.mean(af))), float(np.sqrt(np.mean(ef))), clean


@pytest.mark.parametrize("heading_deg", [-90.0, 0.0, 45.0])
def test_af_window_error_is_proportional_to_position_noise(heading_deg):
    hand = reach_trajectory(OBJ, heading_deg)
    rng = np.random.default_rng(7)
    gains = []
    for sigma in NOISE_M:
        af_rms, ef_rms, clean = rms_window_errors(hand, sigma, rng)
        gains.append(af_rms / sigma)
        # EF: hand and object noise add, sqrt(3 + 3) sigma per sample.
        assert ef_rms / sigma == pytest.approx(np.sqrt(6.0), rel=0.1)
    entry = clean.af.entry_index
    step = np.hypot(*(hand[entry] - hand[entry - 1])[:2])
    radius = np.sqrt(np.mean(np.sum(clean.af.points[:, :2] ** 2, axis=1)))
    # AF: the same translation noise, plus the x axis turning by about sqrt(2) sigma / step (the noise across the
    # entry step), which moves a sample at horizontal distance r from the object by r times that angle.
    predicted_gain = np.sqrt(6.0 + 2.0 * (radius / step) ** 2)
    print(f"heading {heading_deg}: AF error / noise {np.round(gains, 2)}, predicted {predicted_gain:.2f}")
    assert max(gains) / min(gains) < 1.1
    np.testing.assert_allclose(gains, predicted_gain, rtol=0.15)

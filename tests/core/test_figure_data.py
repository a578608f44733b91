"""Figure captions in the report are readable text, not raw mathtext (issue #10 item 8)."""

import pytest

from powerassist.core.figure_data import plain_text


@pytest.mark.parametrize(
    ("label", "text"),
    [
        (r"Bode of $K\,L(e^{j\omega T})$, low friction", "Bode of K L(e^(jωT)), low friction"),
        (r"Curves: $-1/\mathrm{VG}_{max}$ (0.85)", "Curves: -1/VG_max (0.85)"),
        (r"frequency $\omega$ [rad/s] (up to $\pi/T$)", "frequency ω [rad/s] (up to π/T)"),
        (r"$\theta_2 = 15\circ$, $\tau^m$", "θ_2 = 15°, τ^m"),
        ("no math, 5 $ only one dollar", "no math, 5 $ only one dollar"),
    ],
)
def test_mathtext_becomes_plain_text(label, text):
    assert plain_text(label) == text

"""The kernel checks colour names without Qt (`skelarm.colors`); Qt is the oracle: every
name the kernel accepts draws in the GUI, and every name Qt knows is accepted."""

from __future__ import annotations

from PySide6.QtGui import QColor

from skelarm.colors import QT_EXTRA_COLOR_NAMES, SVG_COLOR_NAMES, is_color


def test_the_kernels_colour_names_are_exactly_qts() -> None:
    qt_names = {name.lower() for name in QColor.colorNames()}
    assert qt_names == SVG_COLOR_NAMES | QT_EXTRA_COLOR_NAMES


def test_every_colour_the_kernel_accepts_is_valid_for_qt() -> None:
    samples = [*SVG_COLOR_NAMES, "DarkOrange", "#abc", "#a0b1c2", "#80a0b1c2", "transparent"]
    for name in samples:
        assert is_color(name)
        assert QColor.isValidColorName(name), name


def test_what_the_kernel_refuses_qt_refuses_too() -> None:
    for name in ["purpel", "#12345", "#1234567", "rgb(1, 2, 3)", ""]:
        assert not is_color(name)
        assert not QColor.isValidColorName(name), name

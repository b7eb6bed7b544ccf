"""Colour names a scenario may use (``[task].target.color``, …), checked without Qt.

The kernel never imports Qt, so it carries the SVG 1.1 / CSS named-colour list itself;
Qt's ``QColor`` accepts exactly these names plus ``transparent`` (accepted too), so anything valid
here draws the same in the GUI and in matplotlib. Hex forms: ``#rgb``, ``#rrggbb`` and
``#aarrggbb`` (Qt's alpha-first order).
"""

from __future__ import annotations

import re

__all__ = ["QT_EXTRA_COLOR_NAMES", "SVG_COLOR_NAMES", "color_problem", "is_color"]

SVG_COLOR_NAMES = frozenset(
    [
        "aliceblue",
        "antiquewhite",
        "aqua",
        "aquamarine",
        "azure",
        "beige",
        "bisque",
        "black",
        "blanchedalmond",
        "blue",
        "blueviolet",
        "brown",
        "burlywood",
        "cadetblue",
        "chartreuse",
        "chocolate",
        "coral",
        "cornflowerblue",
        "cornsilk",
        "crimson",
        "cyan",
        "darkblue",
        "darkcyan",
        "darkgoldenrod",
        "darkgray",
        "darkgreen",
        "darkgrey",
        "darkkhaki",
        "darkmagenta",
        "darkolivegreen",
        "darkorange",
        "darkorchid",
        "darkred",
        "darksalmon",
        "darkseagreen",
        "darkslateblue",
        "darkslategray",
        "darkslategrey",
        "darkturquoise",
        "darkviolet",
        "deeppink",
        "deepskyblue",
        "dimgray",
        "dimgrey",
        "dodgerblue",
        "firebrick",
        "floralwhite",
        "forestgreen",
        "fuchsia",
        "gainsboro",
        "ghostwhite",
        "gold",
        "goldenrod",
        "gray",
        "grey",
        "green",
        "greenyellow",
        "honeydew",
        "hotpink",
        "indianred",
        "indigo",
        "ivory",
        "khaki",
        "lavender",
        "lavenderblush",
        "lawngreen",
        "lemonchiffon",
        "lightblue",
        "lightcoral",
        "lightcyan",
        "lightgoldenrodyellow",
        "lightgray",
        "lightgreen",
        "lightgrey",
        "lightpink",
        "lightsalmon",
        "lightseagreen",
        "lightskyblue",
        "lightslategray",
        "lightslategrey",
        "lightsteelblue",
        "lightyellow",
        "lime",
        "limegreen",
        "linen",
        "magenta",
        "maroon",
        "mediumaquamarine",
        "mediumblue",
        "mediumorchid",
        "mediumpurple",
        "mediumseagreen",
        "mediumslateblue",
        "mediumspringgreen",
        "mediumturquoise",
        "mediumvioletred",
        "midnightblue",
        "mintcream",
        "mistyrose",
        "moccasin",
        "navajowhite",
        "navy",
        "oldlace",
        "olive",
        "olivedrab",
        "orange",
        "orangered",
        "orchid",
        "palegoldenrod",
        "palegreen",
        "paleturquoise",
        "palevioletred",
        "papayawhip",
        "peachpuff",
        "peru",
        "pink",
        "plum",
        "powderblue",
        "purple",
        "red",
        "rosybrown",
        "royalblue",
        "saddlebrown",
        "salmon",
        "sandybrown",
        "seagreen",
        "seashell",
        "sienna",
        "silver",
        "skyblue",
        "slateblue",
        "slategray",
        "slategrey",
        "snow",
        "springgreen",
        "steelblue",
        "tan",
        "teal",
        "thistle",
        "tomato",
        "turquoise",
        "violet",
        "wheat",
        "white",
        "whitesmoke",
        "yellow",
        "yellowgreen",
    ]
)
"""The 147 SVG 1.1 colour keywords (lower case; matching ignores case)."""

QT_EXTRA_COLOR_NAMES = frozenset({"transparent"})
"""Names Qt accepts beyond the SVG list."""

_HEX = re.compile(r"#(?:[0-9a-fA-F]{3}|[0-9a-fA-F]{6}|[0-9a-fA-F]{8})")


def is_color(value: object) -> bool:
    """Whether ``value`` is an SVG colour name (any case) or ``#rgb``/``#rrggbb``/``#aarrggbb``."""
    if not isinstance(value, str):
        return False
    name = value.lower()
    return (
        name in SVG_COLOR_NAMES or name in QT_EXTRA_COLOR_NAMES or _HEX.fullmatch(value) is not None
    )


def color_problem(value: object) -> str | None:
    """Why ``value`` is not a colour (None when it is one)."""
    if is_color(value):
        return None
    return (
        f"is {value!r}, not a colour: use an SVG/Qt colour name (e.g. 'purple', "
        "'darkorange') or '#rrggbb'"
    )

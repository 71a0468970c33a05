"""Hostile input for the HMI's tests: every widget a client sees sent values of every kind
(huge, negative, NaN, infinite, empty, letters, wrong types, long strings, nested lists),
properties a browser never sets, forms, the gizmo and messages no browser sends, through
`hmi.wire_client` (viser 1.1.1's wire). Seeded: the same seed sends the same messages.

Only messages that viser can decode are sent here: one it cannot decode (a field of numbers
holding text) ends that one connection, which is a separate test.
"""

from __future__ import annotations

import random
from typing import Any

from hmi.wire_client import WireClient

INPUTS = (
    "GuiButtonMessage",
    "GuiButtonGroupMessage",
    "GuiCheckboxMessage",
    "GuiDropdownMessage",
    "GuiTextMessage",
    "GuiNumberMessage",
    "GuiSliderMessage",
    "GuiVector3Message",
    "GuiProgressBarMessage",
)
VALUES: tuple[Any, ...] = (
    1e30,
    -1e30,
    2**64 - 1,
    -(2**63),
    1e308,
    -1,
    -0.5,
    0,
    2.5,
    float("nan"),
    float("inf"),
    float("-inf"),
    "",
    " ",
    "abc",
    "NaN",
    "1e9",
    "-1",
    "2.5",
    "1e30",
    "<b>x</b> | y",
    "![x](/etc/passwd)",
    "x" * 100_000,
    "\x00\n\t",
    True,
    False,
    None,
    [],
    [1, 2, 3],
    [[[[1]]]],
    {"value": 1},
    b"\x00\xff",
)
BAD_UPDATES: tuple[Any, ...] = (
    {"visible": False},
    {"label": "hacked"},
    {"disabled": True},
    {"value": "1", "visible": False},
    {"no_such_prop": 1},
    {},
    [("value", 1)],
)
BAD_NAMES: tuple[Any, ...] = (2**64 - 1, 1e30, None, "x" * 100_000, [1], "/no/such/node")
POSES: tuple[tuple[Any, Any], ...] = (
    ((1e30, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((float("nan"),) * 4, (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((1.0, 0.0, 0.0, 0.0), (float("inf"), 0.0, 0.0)),
    ((1.0, 0.0, 0.0, 0.0), (1e6, 0.0, 0.0)),
    (("a", "b"), [[1], [2]]),  # wrong lengths: left as sent
    ((1.0, 0.0, 0.0, 0.0), ("x",) * 5),
)


def _random_values(rng: random.Random, n: int) -> list[Any]:
    out: list[Any] = []
    for _ in range(n):
        kind = rng.randrange(4)
        if kind == 0:
            out.append(rng.uniform(-1e12, 1e12))
        elif kind == 1:
            out.append(rng.randrange(-(2**63), 2**64))
        elif kind == 2:
            out.append("".join(chr(rng.randrange(32, 0x2FFF)) for _ in range(rng.randrange(60))))
        else:
            out.append(" ".join(f"{rng.uniform(-1e3, 1e3):.6g}" for _ in range(rng.randrange(8))))
    return out


def widgets(client: WireClient) -> list[dict]:
    """The creation messages of every input the client was sent."""
    return [m for m in client.messages() if m["type"] in INPUTS]


def fuzz(
    client: WireClient, rng: random.Random, *, press: bool, spare: tuple[str, ...] = ()
) -> int:
    """Send the hostile messages from ``client``; buttons are pressed only with ``press``
    (never those labelled in ``spare``). Returns how many were sent."""
    messages: list[tuple[str, dict]] = []
    values = [*VALUES, *_random_values(rng, 12)]
    forms = set()
    for w in widgets(client):
        button = w["type"] == "GuiButtonMessage"
        for value in values:
            if value is True and button and (not press or w["props"]["label"] in spare):
                continue
            messages.append(("GuiUpdateMessage", {"uuid": w["uuid"], "updates": {"value": value}}))
        messages += [("GuiUpdateMessage", {"uuid": w["uuid"], "updates": u}) for u in BAD_UPDATES]
        forms.add(w.get("container_uuid"))
    messages += [("GuiUpdateMessage", {"uuid": n, "updates": {"value": 1}}) for n in BAD_NAMES]
    messages += [("GuiFormSubmitMessage", {"uuid": f}) for f in forms if f]
    messages += [("GuiFormDirtyMessage", {"uuid": u}) for u in (*forms, *BAD_NAMES) if u]
    for name in ("/gizmo", *BAD_NAMES):
        messages.append(("TransformControlsDragStartMessage", {"name": name}))
        for wxyz, position in POSES:
            body = {"name": name, "wxyz": wxyz, "position": position}
            messages.append(("TransformControlsUpdateMessage", body))
        messages.append(("TransformControlsDragEndMessage", {"name": name, "owner": 7}))
    uuid = next(w["uuid"] for w in widgets(client))
    messages += [
        ("ShareUrlRequest", {}),
        ("ShareUrlDisconnect", {}),
        ("GuiRemoveMessage", {"uuid": uuid}),
        ("ResetGuiMessage", {}),
        ("RunJavascriptMessage", {"source": "alert(1)"}),
        ("GuiButtonHoldMessage", {"uuid": uuid, "frequency": 1e30}),
        ("CommandTriggerMessage", {"uuid": uuid}),
    ]
    rng.shuffle(messages)
    for type_, fields in messages:
        client.send(type_, **fields)
    return len(messages)

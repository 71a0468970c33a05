"""03 — The paper's M-20iA test: the cube is moved, the desired pose follows it.

The pin is taught over the hole; the cube is then put in new configurations, and each time
the robot goes to its taught position, corrects onto the hole where it now is, and inserts.

Run: python examples/03_cube_test.py
"""

from __future__ import annotations

from engine.sim.experiment import run_cube_test

MOVES = [  # x, y, z [mm], w, p, r [deg] in the cube's own frame
    [0, 0, 0, 0, 0, 0],
    [20, -15, 0, 0, 0, 5],
    [-10, 25, 0, 0, 0, -8],
]


def main() -> dict:
    result = run_cube_test("m20ia", MOVES)
    for row in result["rows"]:
        ins = row["insertion"]
        print(
            f"cube moved {row['cube_move']}: {row['reason']} in "
            f"{row['time_to_tolerance_s']:.2f} s, pin fits: {ins and ins['fits']}"
        )
    return result


if __name__ == "__main__":
    main()

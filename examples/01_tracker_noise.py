"""01 — The tracker's noise on a fixed model, raw and after the paper's RMS filter.

Run: python examples/01_tracker_noise.py
"""

from __future__ import annotations

from engine.reproduce.noise import reproduce_noise


def main(repeats: int = 20) -> dict:
    result = reproduce_noise("lrmate200ic", repeats=repeats, seed=0)
    for row in result["rows"]:
        print(f"{row['quantity']:<30} paper {row['paper']:.3f} mm   sim {row['sim']:.4f} mm")
    return result


if __name__ == "__main__":
    main()

"""``act2comm erasure``: the best block code of one Lucky Wheel round on its BEC(0.2), the BER
floor of a round without feedback, next to the paper's BERs
(:mod:`act2comm.theory.erasure_codes`; 2 minutes)."""

from __future__ import annotations

from act2comm.theory.erasure_codes import PAPER_BER, round_floors


def add_arguments(parser) -> None:
    pass  # no options


def run(args) -> int:
    rows = round_floors()
    print(f"{'rate':5} {'code':31} {'BER, one round on BEC(0.2)':>27} {'paper, k = 12':>14}")
    for rate, name, ber in rows:
        print(f"{rate:5} {name:31} {ber:27.3g} {PAPER_BER[rate]:14.3g}")
    return 0

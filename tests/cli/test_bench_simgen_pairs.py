"""scripts/bench_simgen.py's target ratio: generator runs timed in alternation with bare pyrender passes."""
import statistics


def test_each_generator_run_is_set_against_the_bare_passes_on_its_two_sides(script):
    """Bare passes at 10, 14, 12, 8 frames/s (the machine drifting), generator runs at 6, 9, 6 frames/s in between:
    ratios 6 / 12, 9 / 13, 6 / 10 = 0.5, 0.692, 0.6 (median 0.6), where one run against the mean bare pass
    (11) would say 0.55 or 0.82 depending on which run."""
    calls = []
    bare, gen = iter([10.0, 14.0, 12.0, 8.0]), iter([6.0, 9.0, 6.0])

    def bare_rate():
        calls.append("bare")
        return next(bare)

    def generate_rate():
        calls.append("generate")
        return next(gen)

    ratios = script("bench_simgen").paired_ratios(bare_rate, generate_rate, 3)
    assert calls == ["bare", "generate", "bare", "generate", "bare", "generate", "bare"]
    assert [round(r, 6) for r in ratios] == [0.5, round(9 / 13, 6), 0.6]
    assert statistics.median(ratios) == 0.6

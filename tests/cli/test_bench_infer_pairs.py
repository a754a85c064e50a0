"""scripts/bench_infer.py's target ratio: the paper pipeline and the reference timed in alternation (paired_ms)."""


def test_pairs_alternate_and_the_ratio_is_the_median_of_the_pairs(monkeypatch, script):
    """On a fake clock: a takes 3, 3, 30 (one disturbed call), b takes 1, 1, 1 units after two warm-up pairs; the
    pairs' ratios are 3, 3, 30: median 3, where the ratio of separate means would say 12."""
    bench_infer = script("bench_infer")
    clock = [0.0]
    calls = []
    a_times, b_times = iter([9.0, 9.0, 3.0, 3.0, 30.0]), iter([9.0, 9.0, 1.0, 1.0, 1.0])

    def step(name, times):
        def fn():
            calls.append(name)
            clock[0] += next(times) / 1e3  # milliseconds
        return fn

    monkeypatch.setattr(bench_infer.time, "perf_counter", lambda: clock[0])
    monkeypatch.setattr(bench_infer.time, "sleep", lambda s: calls.append(f"sleep {s}"))
    out = bench_infer.paired_ms(step("a", a_times), step("b", b_times), warmup=2, repeat=3, pause_s=0.5)
    assert calls == ["sleep 0.5", "a", "sleep 0.5", "b"] * 5  # an untimed pause before every call
    assert abs(out["ratio"] - 3.0) < 1e-9 and abs(out["a_ms"] - 3.0) < 1e-9 and abs(out["b_ms"] - 1.0) < 1e-9
    assert out["pairs"] == 3

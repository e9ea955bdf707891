"""Model speed: one online streaming step (forward, eval mode) and forward + backward of a k=10 window,
at 50/100/200/400 objects, default width (model=streammotp), 1 and 2 CPU threads, with peak
memory. Target: online step <= 50 ms at 200 objects on one core.

``python -m bench bench_model [--quick] [--threads=1,2] [--dim=64 --heads=4]``; writes bench/results/model.json
(``model_dim64.json`` for another width). ``--widths``: only the online step, 1 thread, of the default,
``model=streammotp_deep`` and the demo's size (conf/demo.yaml) side by side in one run ->
bench/results/model_widths.json.
"""

import json
import os
import resource
import statistics
import sys
import time
import multiprocessing
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from model_fixtures import make_window  # noqa: E402

from streammotp.model import ModelConfig, build_model, rollout, window_loss  # noqa: E402

from bench.options import option  # noqa: E402

RESULTS = Path(__file__).parent / "results" / "model.json"


def _window(n: int, k: int):
    return make_window(batch=1, k=k, n_inst=int(n * 0.9), n_slots=n, n_fp=n - int(n * 0.9) - 0, seed=0,
                       spread=max(30.0, 4.0 * n ** 0.5), p_det=1.0)


def _time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _status_mb(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return float(line.split()[1]) / 1024
    raise RuntimeError(f"/proc/self/status has no {field}")


def _child_peak(n: int, online: bool, cfg: ModelConfig) -> tuple[float, float]:
    """In a fresh process: (RSS after building model and data, peak RSS during the run), MB.
    The peak (VmHWM) is reset first through /proc/self/clear_refs, so import-time peaks do not count."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = build_model(cfg)
    win = _window(n, 10)
    Path("/proc/self/clear_refs").write_text("5")
    base = _status_mb("VmRSS")
    if online:
        model.eval()
        with torch.no_grad():
            rollout(model, win[:, 1:2])
    else:
        losses, _ = window_loss(model, win)
        losses["loss"].backward()
    return base, _status_mb("VmHWM")


def _peak_mb(n: int, online: bool, cfg: ModelConfig) -> float:
    """Peak resident memory added by one run (torch's allocator is invisible to tracemalloc)."""
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        base, peak = pool.apply(_child_peak, (n, online, cfg))
    return peak - base


def _gflop(fn) -> float:
    """Floating-point operations of one call (torch's FlopCounterMode: matmuls/attention), GFLOP."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    return counter.get_total_flops() / 1e9


def _calibration() -> dict:
    """How busy the machine was: load average and single-thread matmul GFLOP/s."""
    torch.set_num_threads(1)
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    a @ b
    t = time.perf_counter()
    for _ in range(5):
        a @ b
    gflops = 5 * 2 * 1024**3 / (time.perf_counter() - t) / 1e9
    return {"loadavg_1m": os.getloadavg()[0], "cpus": os.cpu_count(), "matmul_gflops_1thread": gflops}


def named_widths() -> dict[str, dict]:
    """Model overrides of the sizes the project names: the default, ``model=streammotp_deep`` and the demo's
    (``experiment=demo``): the ``model.*`` values each composes that differ from the default's."""
    from omegaconf import OmegaConf

    from streammotp.hydra_app import compose

    def model(*overrides: str) -> dict:
        node = compose(overrides=["paths.root=.", *overrides]).model
        return {k: v for k, v in OmegaConf.to_container(node, resolve=True).items() if k != "name"}

    default = model()
    return {name: {k: v for k, v in model(*over).items() if v != default[k]}
            for name, over in (("default", ()), ("deep", ("model=streammotp_deep",)), ("demo", ("experiment=demo",)))}


def compare_widths(calib: dict, sizes: list[int]) -> int:
    """Online step (eval, no grad, 1 thread) of the named sizes, interleaved per object count."""
    torch.set_num_threads(1)
    widths = named_widths()
    models = {}
    for name, w in widths.items():
        torch.manual_seed(0)
        models[name] = build_model(ModelConfig(**w)).eval()
    rows = []
    for n in sizes:
        frame = _window(n, 10)[:, 1:2]
        row = {"objects": n}
        for name, model in models.items():
            def online():
                with torch.no_grad():
                    rollout(model, frame)
            row[f"{name}_step_ms"] = 1e3 * _time(online, 5)
        rows.append(row)
        print(f"N={n:4d}  " + "  ".join(f"{k} {v:7.1f}" for k, v in row.items() if k != "objects"), flush=True)
    params = {name: m.num_parameters for name, m in models.items()}
    print(f"\n{'objects':>7} " + " ".join(f"{name + ' ms':>11}" for name in widths))
    for r in rows:
        print(f"{r['objects']:>7} " + " ".join(f"{r[name + '_step_ms']:>11.1f}" for name in widths))
    for name, w in widths.items():
        print(f"  {name}: {w or 'model=streammotp'}, {params[name]} parameters")
    out = RESULTS.with_name("model_widths.json")
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"widths": widths, "params": params, "machine": calib, "rows": rows}, indent=2))
    return 0


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    calib = _calibration()
    print(f"machine: {calib['cpus']} CPUs, load {calib['loadavg_1m']:.1f}, "
          f"1-thread matmul {calib['matmul_gflops_1thread']:.1f} GFLOP/s")
    sizes = [50, 100] if quick else [50, 100, 200, 400]
    if "--widths" in argv:
        return compare_widths(calib, sizes)
    threads = [int(x) for x in option(argv, "threads", "1" if quick else "1,2").split(",")]
    torch.manual_seed(0)
    width = {k: int(v) for k in ("dim", "heads") if (v := option(argv, k, ""))}
    cfg = ModelConfig(**width)
    model = build_model(cfg)
    print(f"model: dim={cfg.dim} heads={cfg.heads} layers={cfg.num_layers} K={cfg.num_modes} "
          f"k_nn={cfg.neighbours} dual_tokens={cfg.dual_tokens}, {model.num_parameters} parameters")
    rows = []
    for n in sizes:
        win = _window(n, 10)
        frame = win[:, 1:2]
        for th in threads:
            torch.set_num_threads(th)
            model.eval()

            def online():
                with torch.no_grad():
                    rollout(model, frame)

            model.train()

            def train_window():
                losses, _ = window_loss(model, win)
                losses["loss"].backward()
                model.zero_grad(set_to_none=True)

            model.eval()
            gflop = _gflop(online) if th == 1 else float("nan")
            t_step = _time(online, 3 if quick else 5)
            model.train()
            t_win = _time(train_window, 1)
            mem_step = _peak_mb(n, True, cfg) if th == 1 else float("nan")
            mem_win = _peak_mb(n, False, cfg) if th == 1 else float("nan")
            rows.append({"objects": n, "threads": th, "step_ms": 1e3 * t_step, "step_gflop": gflop,
                         "step_peak_mb": mem_step,
                         "window10_fwd_bwd_s": t_win, "window10_peak_mb": mem_win})
            print(f"N={n:4d} threads={th}  step {1e3 * t_step:7.1f} ms  {gflop:5.2f} GFLOP (+{mem_step:6.1f} MB)   "
                  f"k=10 fwd+bwd {t_win:6.2f} s  (+{mem_win:7.1f} MB)", flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\n{'objects':>7} {'threads':>7} {'step ms':>9} {'GFLOP':>6} {'step +MB':>9} {'k10 fwd+bwd s':>14} {'k10 +MB':>9}")
    for r in rows:
        print(f"{r['objects']:>7} {r['threads']:>7} {r['step_ms']:>9.1f} {r['step_gflop']:>6.2f} {r['step_peak_mb']:>9.1f} "
              f"{r['window10_fwd_bwd_s']:>14.2f} {r['window10_peak_mb']:>9.1f}")
    target = [r for r in rows if r["objects"] == 200 and r["threads"] == 1]
    if target:
        print(f"online step at 200 objects, 1 thread: {target[0]['step_ms']:.1f} ms (target <= 50 ms)")
    results = RESULTS if "dim" not in width else RESULTS.with_name(f"model_dim{cfg.dim}.json")
    results.parent.mkdir(exist_ok=True)
    results.write_text(json.dumps({"config": {"defaults": "model=streammotp", **width}, "params": model.num_parameters,
                                   "max_rss_mb": rss, "machine": calib, "rows": rows,
                                   "note": "+MB = peak RSS added by one run, measured in a fresh process (1 thread)"},
                                  indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

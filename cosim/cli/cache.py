"""``cosim cache``: the spin-up and optimal-schedule caches, listed or cleared."""
from __future__ import annotations

import time


def cmd_cache(args) -> int:
    """The spin-up and optimal-schedule caches: list them, or clear them."""
    import shutil

    from ..engine.cache import default_cache_dir, discretization_dir
    from ..engine.feedforward import optimal_cache_dir
    folders = {"spin-up": default_cache_dir(), "optimal": optimal_cache_dir(),
               "discretization": discretization_dir(default_cache_dir())}
    total_n = total_bytes = 0
    for kind, folder in folders.items():
        entries = sorted(folder.iterdir()) if folder.is_dir() else []
        sizes = [sum(f.stat().st_size for f in e.rglob("*") if f.is_file()) if e.is_dir()
                 else e.stat().st_size for e in entries]
        total_n, total_bytes = total_n + len(entries), total_bytes + sum(sizes)
        if args.action == "list":
            print(f"{kind}: {folder} ({len(entries)} entries, {sum(sizes) / 1e6:.1f} MB)")
            for e, size in zip(entries, sizes):
                when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.stat().st_mtime))
                print(f"  {e.name[:40]:40s} {size / 1e6:8.2f} MB  {when}")
        else:
            for e in entries:
                shutil.rmtree(e) if e.is_dir() else e.unlink()
    if args.action == "clear":
        print(f"removed {total_n} entries ({total_bytes / 1e6:.1f} MB); the next run spins "
              f"up again")
    return 0


def add_to(sub) -> None:
    ca = sub.add_parser("cache", help="list or clear the spin-up and optimal-schedule caches")
    ca.add_argument("action", choices=["list", "clear"], nargs="?", default="list")
    ca.set_defaults(func=cmd_cache)

"""``map.png``: the field of a run (the paper's fig:Groningen, its mesh, and fig:density).

Three panels, coordinates in km:
  * the geometry: the outline, the output regions (each triangle coloured by its
    region), the mesh the plant ran on, and the wells;
  * the simulated density of the run's events, n(x) = node_events / A [events/km^2]
    (:mod:`cosim.results.event_map`), drawn as the P1 field it is;
  * the fitted density d(x) scaled to the same total, N d(x) / int d dA, on the same
    colour scale: where the plant's law puts its sensitivity, against where the run's
    pressure changes put the events.
The figure says on its face that neither panel is observed: the repository holds no
event catalogue.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reservoir.production import EPOCH_YEAR
from reservoir.units import SECONDS_PER_YEAR

from .event_map import EventMap

#: the regions' fill colours: light, so that the mesh and the wells stay readable
REGION_FILL = ["#fbb4ae", "#b3cde3", "#ccebc5", "#decbe4", "#fed9a6", "#ffffcc", "#e5d8bd",
               "#fddaec", "#f2f2f2"]


def plot_map(events_map: EventMap, path: Path, title: str, summary: dict | None = None) -> Path:
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    from matplotlib.tri import Triangulation

    from .plots import _pyplot, _save
    plt = _pyplot()
    disc, geometry = events_map.mesh, events_map.geometry
    mesh = disc.mesh
    x, y = mesh.mesh.p / 1e3
    tri = Triangulation(x, y, mesh.mesh.t.T)
    outline = np.vstack([geometry.outline_km, geometry.outline_km[:1]])
    wells = geometry.well_positions_km
    names = geometry.event_region_names
    fig, axes = plt.subplots(1, 3, figsize=(15, 6.2), sharex=True, sharey=True,
                             layout="constrained")

    ax = axes[0]
    colours = ListedColormap([REGION_FILL[i % len(REGION_FILL)] for i in range(len(names))])
    ax.tripcolor(tri, facecolors=mesh.element_region.astype(float), cmap=colours,
                 vmin=-0.5, vmax=len(names) - 0.5)
    ax.triplot(tri, color="0.45", lw=0.25 if mesh.n_elements < 5000 else 0.1)
    ax.plot(wells[:, 0], wells[:, 1], "k^", ms=4)
    for name, (wx, wy) in zip(geometry.well_names, wells):
        ax.annotate(name, (wx, wy), xytext=(2, 2), textcoords="offset points", fontsize=5)
    ax.legend(handles=[Patch(facecolor=REGION_FILL[i % len(REGION_FILL)], edgecolor="0.3",
                             label=n) for i, n in enumerate(names)] +
              [plt.Line2D([], [], color="k", marker="^", ls="", ms=4,
                          label=f"{geometry.n_wells} wells")],
              fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3,
              frameon=False)
    ax.set_title(f"regions, wells and mesh\n(refinement {events_map.refinement}: "
                 f"{mesh.n_elements} triangles, {disc.n_nodes} nodes)", fontsize=9)

    simulated, fitted = events_map.density_per_km2(), events_map.fitted_per_km2()
    top = max(float(simulated.max()), float(fitted.max()), 1e-300)
    since, until = (EPOCH_YEAR + t / SECONDS_PER_YEAR
                    for t in (events_map.since_s, events_map.until_s))
    for ax, field, what in ((axes[1], simulated,
                             f"simulated: the run's events per km²\n"
                             f"{since:.1f}–{until:.1f}, N = {events_map.events:.3g} "
                             f"(peak {simulated.max():.3g}/km²)"),
                            (axes[2], fitted,
                             f"fitted event density d(x), scaled to the same N\n"
                             f"(the law's γ1(x) = γ1ᴹ d(x); peak {fitted.max():.3g}/km²)")):
        shaded = ax.tripcolor(tri, field, shading="gouraud", cmap="viridis", vmin=0.0,
                              vmax=top)
        ax.plot(wells[:, 0], wells[:, 1], "w^", ms=3, mec="k", mew=0.4)
        ax.set_title(what, fontsize=9)
    bar = fig.colorbar(shaded, ax=list(axes[1:]), shrink=0.8, aspect=30)
    bar.set_label("events per km² (one colour scale for both)")
    for ax in axes:
        ax.plot(outline[:, 0], outline[:, 1], "k", lw=1.0)
        ax.set_aspect("equal")
        ax.set_xlabel("x [km]")
    axes[0].set_ylabel("y [km]")
    fig.suptitle(f"{title}: where the events fall. Both density panels are model "
                 f"results: this repository holds no event catalogue", fontsize=10)
    return _save(fig, Path(path), layout=False, summary=summary)

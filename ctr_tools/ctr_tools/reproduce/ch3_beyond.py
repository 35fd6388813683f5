"""Beyond Ch. 3: a better PRB for force sensing (tip joint, optimised segments, exact PRB
statics, the continuum inverse) and tracker noise. Called by :func:`.ch3.run`."""
import numpy as np

from ctr_estimator.estimator import ForceEstimator
from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import fit_prb
from ctr_estimator.stiffness import ProposedModel, prb_inverse_statics

from .common import Prose, Section, progress_bar, table
from .grid import Grid

MOMENT_FORCE = 7.5e-3                  # N
MOMENT_RANGE = 2e-4                    # N m, tip moments in [-200, 200] mN.mm
LENGTH_BOUNDS = (0.05, 3.0)            # first/last segment as a fraction of the others
ANGLE_ARM = 0.01                       # m: angle noise = position noise / 10 mm
NOISE_FLOOR = 1e-6                     # m, the weights' noise when noise-free


def _statics(model, tip_deflections, stride):
    return np.array([prb_inverse_statics(model, dp)[0] for dp in tip_deflections[::stride]])


def _optimised_lengths(tube, dof, sets, fit_loads, grid, progress):
    """First and last segment lengths (fractions of the others) minimising the proposed
    estimate's MAE over ``sets``; Nelder-Mead within LENGTH_BOUNDS."""
    from scipy.optimize import minimize

    from .ch3 import force_mae

    def lengths(z):
        shape = np.ones(dof)
        shape[0], shape[-1] = z
        return shape * tube.length / shape.sum()

    bar = iter(progress_bar(range(grid.optimiser_evaluations), progress,
                            desc="optimising segment lengths", leave=False))

    def objective(z):
        next(bar, None)
        proposed = ProposedModel(fit_prb(tube, dof, fit_loads, segment_lengths=lengths(z)).model)
        return float(np.mean([sum(v for v in force_mae(proposed.wrench(d), w) if v is not None)
                              for w, d in sets]))

    result = minimize(objective, x0=[1.0, 1.0], method="Nelder-Mead", bounds=[LENGTH_BOUNDS] * 2,
                      options={"maxfev": grid.optimiser_evaluations, "xatol": 1e-3,
                               "fatol": 1e-3})
    return lengths(result.x), result.x


def better_prb(tube, fit_loads, loads, measured, grid, progress):
    """Proposed and exact-PRB-statics MAE for PRB variants, with and without tip moments."""
    from .ch3 import continuum_estimates, deflections, force_mae

    forces, angles, moments = grid.moment_loads
    moment_loads = LoadGrid.from_spec((0.0, MOMENT_FORCE, forces), angles,
                                      (-MOMENT_RANGE, MOMENT_RANGE, moments)).wrenches
    moment_measured = deflections(tube, moment_loads)
    small, large = grid.better_dofs
    optimised, fractions = _optimised_lengths(
        tube, small, [(loads, measured), (moment_loads, moment_measured)], fit_loads, grid,
        progress)
    variants = {"thesis_small": (small, False, None), "tip_small": (small, True, None),
                "optimised_small": (small, False, optimised), "thesis_large": (large, False, None),
                "tip_large": (large, True, None)}
    stride = grid.statics_stride
    data, rows = {"optimised_fractions": [float(v) for v in fractions],
                  "moment_loads": len(moment_loads), "dofs": [small, large],
                  "stride": stride}, []
    for key, (dof, tip, lengths) in progress_bar(variants.items(), progress, desc="better PRB"):
        model = fit_prb(tube, dof, fit_loads, segment_lengths=lengths, tip_joint=tip).model
        proposed = ProposedModel(model)
        data[key] = {"table31_proposed": force_mae(proposed.wrench(measured), loads)[:2],
                     "table31_prb_statics": force_mae(_statics(model, measured, stride),
                                                      loads[::stride])[:2],
                     "moments_proposed": force_mae(proposed.wrench(moment_measured),
                                                   moment_loads),
                     "moments_prb_statics": force_mae(_statics(model, moment_measured, stride),
                                                      moment_loads[::stride])}
        rows.append([_label(key, dof, fractions), *data[key]["table31_proposed"],
                     *data[key]["table31_prb_statics"], *data[key]["moments_proposed"],
                     *data[key]["moments_prb_statics"]])
    continuum, _, _ = continuum_estimates(tube, moment_measured)
    data["continuum_moments"] = force_mae(continuum, moment_loads)
    rows.append(["continuum inverse", *[None] * 7, *data["continuum_moments"]])
    header = ["PRB", "T3.1 prop fx", "T3.1 prop fy", "T3.1 exact fx", "T3.1 exact fy",
              "mom prop fx", "mom prop fy", "mom prop m", "mom exact fx", "mom exact fy",
              "mom exact m"]
    return table(header, rows), data


def _label(key, dof, fractions):
    layout = key.split("_")[0]
    if layout == "tip":
        return f"tip joint, {dof - 1} links + tip"
    if layout == "optimised":
        return (f"{dof} links, first/last = {fractions[0]:.2f}/{fractions[1]:.2f} x the others "
                "(optimised)")
    return f"thesis layout, {dof} links"


def noise_study(tube, fit_loads, loads, measured, grid):
    """Gaussian tracker noise on the Table 3.1 set: proposed, continuum, point contact."""
    from .ch3 import continuum_estimates, force_mae

    model = fit_prb(tube, grid.table31_dof, fit_loads, tip_joint=True).model
    rng = np.random.default_rng(2022)
    stride = grid.noise_stride
    unloaded = ForceEstimator(model).unloaded_tip(tube.length)
    rows, data = [], {}
    for sigma in grid.noise_sigmas:
        noisy = measured + rng.normal(0.0, 1.0, measured.shape) * [sigma, sigma,
                                                                    sigma / ANGLE_ARM]
        continuum, failures, _ = continuum_estimates(tube, noisy[::stride])
        entry = {"proposed": force_mae(ProposedModel(model).wrench(noisy), loads)[:2],
                 "continuum": force_mae(continuum, loads[::stride])[:2]}
        weights = (max(sigma, NOISE_FLOOR), max(sigma, NOISE_FLOOR) / ANGLE_ARM)
        for method in ("proposed", "continuum"):
            estimator = ForceEstimator(model, method, point_contact=True, tracker_noise=weights)
            results = [estimator.estimate(unloaded + dp, tube.length) for dp in noisy[::stride]]
            entry[f"point_contact_{method}"] = force_mae(
                np.array([r.wrench for r in results]), loads[::stride])[:2]
            failures += sum(not r.valid for r in results)
        entry["failures"] = failures
        data[f"{sigma * 1e6:g}um"] = entry
        rows.append([f"{sigma * 1e6:g} um", *entry["proposed"], *entry["continuum"],
                     *entry["point_contact_proposed"], *entry["point_contact_continuum"],
                     str(failures)])
    header = ["tracker noise (x, y; theta = sigma / 10 mm)", "proposed fx", "proposed fy",
              "continuum fx", "continuum fy", "point-contact proposed fx",
              "point-contact proposed fy", "point-contact continuum fx",
              "point-contact continuum fy", "failures"]
    return table(header, rows), data


def run(tube, fit_loads, loads, measured, grid: Grid, progress: bool) -> Section:
    """The two studies and their text."""
    tables = {}
    better_text, tables["better_prb"] = better_prb(tube, fit_loads, loads, measured, grid,
                                                   progress)
    noise_text, tables["noise"] = noise_study(tube, fit_loads, loads, measured, grid)
    p = Prose(tables)
    return Section("\n".join(_better_markdown(better_text, p) + _noise_markdown(noise_text, p,
                                                                                grid)),
                   tables, p)


def _total(errors):
    return sum(e for e in errors if e is not None)


def _better_markdown(text, p):
    b = p.tables["better_prb"]
    small, large = (p.given(n) for n in b["dofs"])
    exact_wins = (_total(b["thesis_large"]["table31_prb_statics"])
                  < _total(b["thesis_large"]["table31_proposed"]))
    return ["### Beyond the thesis: a better PRB and the continuum inverse", "",
            f"T3.1 = the Table 3.1 set (force only); mom = {p.num('better_prb/moment_loads', 'd')}"
            f" loads with tip moments in [{p.given(-200)}, {p.given(200)}] mN.mm. prop = "
            "proposed Eq. (3.14), exact = PRB statics solved exactly for the measured deflection "
            f"(every {p.num('better_prb/stride', 'd')}th load). MAE in % of the largest "
            "component.", "", text, "",
            f"At {small} DoF the exact PRB statics gives "
            f"{p.num('better_prb/thesis_small/table31_prb_statics/0', '.3g')} / "
            f"{p.num('better_prb/thesis_small/table31_prb_statics/1', '.3g')} % on T3.1 against "
            f"the eta approximation's {p.num('better_prb/thesis_small/table31_proposed/0', '.3g')}"
            f" / {p.num('better_prb/thesis_small/table31_proposed/1', '.3g')} %; at {large} DoF "
            + ("the exact solve is better" if exact_wins else "the exact solve is still worse")
            + " (the PRB's discretisation error falls with n). The thesis layout has no joint "
            "for the bending of the last half segment, so under a tip moment its fx error is "
            f"{p.num('better_prb/thesis_small/moments_proposed/0', '.3g')} % (proposed, "
            f"{small} DoF); an elastic tip joint on a zero-length link (`fit_prb(..., "
            "tip_joint=True)` / `ctr prb fit --tip-joint`) brings it to "
            f"{p.num('better_prb/tip_small/moments_proposed/0', '.3g')} %. Optimising the first "
            "and last segment lengths (Nelder-Mead on the proposed MAE of both sets) ends at "
            f"{p.num('better_prb/optimised_fractions/0', '.2f')} / "
            f"{p.num('better_prb/optimised_fractions/1', '.2f')} x the others (bounds "
            f"{p.given(LENGTH_BOUNDS[0])} to {p.given(LENGTH_BOUNDS[1])}). The continuum inverse "
            f"gives {p.num('better_prb/continuum_moments/0', '.2g')} / "
            f"{p.num('better_prb/continuum_moments/1', '.2g')} / "
            f"{p.num('better_prb/continuum_moments/2', '.2g')} % with moments.", ""]


def _noise_markdown(text, p, grid):
    keys = [f"{s * 1e6:g}um" for s in grid.noise_sigmas]
    noisiest, clean = keys[-1], keys[0]
    return ["### Tracker noise (tip-joint PRB, Table 3.1 set)", "",
            "Gaussian noise of standard deviation sigma on x and y and sigma / "
            f"{p.given(10)} mm on theta (our reading of a tracker's angle noise), seeded. MAE "
            "in % of the largest force.", "", text, "",
            f"At {p.given(grid.noise_sigmas[-1] * 1e6)} um the proposed estimate's error is "
            f"{p.num(f'noise/{noisiest}/proposed/0', '.3g')} / "
            f"{p.num(f'noise/{noisiest}/proposed/1', '.3g')} % (noise-free "
            f"{p.num(f'noise/{clean}/proposed/0', '.3g')} / "
            f"{p.num(f'noise/{clean}/proposed/1', '.3g')} %) and the continuum inverse's "
            f"{p.num(f'noise/{noisiest}/continuum/0', '.3g')} / "
            f"{p.num(f'noise/{noisiest}/continuum/1', '.3g')} %: noise, not the model, limits "
            "intrinsic sensing. Knowing that a contact applies no moment (point contact, Ch. 4: "
            "`ForceEstimator(..., point_contact=True, tracker_noise=(sigma_p, sigma_theta))`, a "
            "noise-weighted least-squares fit of (fx, fy) with `m = 0`) gives "
            f"{p.num(f'noise/{noisiest}/point_contact_proposed/0', '.3g')} / "
            f"{p.num(f'noise/{noisiest}/point_contact_proposed/1', '.3g')} % there.", ""]

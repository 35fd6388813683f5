"""How large the reproduction is: :data:`FULL` is the thesis's set-up, :data:`QUICK` a small
grid with the same structure for a fast test."""
from dataclasses import dataclass

#: The closed-loop studies of Ch. 4.5.1, in the thesis's order.
STUDIES = ("case1-soft-a", "case1-soft-b", "case1-hard", "case2-soft", "case2-harder")


@dataclass(frozen=True)
class Grid:
    """Load sets as (forces, directions, moments) counts; DoF lists; run lengths.

    Attributes mirror the thesis's set-ups (defaults); a smaller grid keeps every table and
    every sentence of the report, with fewer rows and shorter runs.
    """

    dofs: tuple = (3, 4, 10, 15, 20)               # Tables 2.2-2.10
    shape_dofs: tuple = (3, 4, 5, 10, 30)          # Table 2.1 / Fig. 2.4
    catheter_loads: tuple = (11, 10, 31)           # Ch. 2.4.1: 3410 loads
    ctr_loads: tuple = (11, 20, 31)                # Ch. 2.4.2: 6820 loads
    segment_units: int = 15                        # Fig. 2.7: l_i multiples of S / 15
    segment_max_units: int = 11
    variable_dof: int = 30                         # Fig. 2.11
    variable_lengths: int = 12
    algorithm1_loads: tuple = (4, 10, 4)
    algorithm1_evaluations: int = 300
    table31_loads: tuple = (101, 20)               # Table 3.1: 2020 loads
    figure31_directions: int = 40                  # Fig. 3.1-3.2: 3 x 40 loads
    figure31_dofs: tuple = (4, 20)
    table31_dof: int = 20
    eta_points: int = 41                           # Fig. 3.4
    better_dofs: tuple = (20, 40)
    moment_loads: tuple = (6, 20, 5)
    optimiser_evaluations: int = 60
    noise_sigmas: tuple = (0.0, 5e-6, 20e-6, 50e-6)
    noise_stride: int = 4
    statics_stride: int = 5
    studies: tuple = STUDIES
    duration: float | None = None                  # s; None: each scenario's own
    trackers: tuple | None = None                  # tracker case labels; None: all


FULL = Grid()
QUICK = Grid(dofs=(3, 4), shape_dofs=(3, 4, 5), catheter_loads=(3, 4, 3), ctr_loads=(3, 6, 3),
             segment_units=5, segment_max_units=3, variable_dof=6, variable_lengths=4,
             algorithm1_loads=(2, 4, 2), algorithm1_evaluations=20, table31_loads=(6, 6),
             figure31_directions=6, figure31_dofs=(4, 6), table31_dof=6, eta_points=5,
             better_dofs=(6, 8), moment_loads=(3, 4, 3), optimiser_evaluations=6,
             noise_sigmas=(0.0, 5e-6), noise_stride=5, statics_stride=5,
             studies=("case1-soft-a", "case1-soft-b"), duration=0.4,
             trackers=("latency 2 ms", "noise 10 nm", "no noise, point contact"))

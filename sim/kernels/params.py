"""Layout of the float64 parameter vector the step kernels read (all SI).

The engine fills one ``(N_PARAMS,)`` array from the scenario; kernels index it with these
module constants (numba folds them into the code).
"""

from __future__ import annotations

DT = 0  # time step, s
GRAVITY = 1  # m/s^2, acting in -y
E_STAR = 2  # effective Young's modulus grain-grain (= grain-wall, same material), Pa
G_STAR = 3  # effective shear modulus grain-grain (= grain-wall), Pa
DAMP = 4  # -2 sqrt(5/6) beta, beta = ln e / sqrt(ln^2 e + pi^2) (>= 0)
MU = 5  # grain-grain Coulomb friction (strength-reduced)
MU_ROLL = 6  # rolling friction coefficient
MU_WALL = 7  # grain-wall and grain-plate Coulomb friction
X_MIN = 8  # left wall x, m
X_MAX = 9  # right wall x, m
Y_FLOOR = 10  # floor y, m
PLATE_ON = 11  # 1.0 when the plate is in
PLATE_X = 12  # plate centre x, m
PLATE_Y0 = 13  # plate bottom y at PLATE_T0, m
PLATE_HALF_WIDTH = 14  # m
PLATE_SPEED = 15  # downward speed, m/s
PLATE_T0 = 16  # time the plate starts moving, s
PLATE_DURATION = 17  # moving time, s
BOND_KN = 18  # bond normal stiffness per area, N/m^3
BOND_KT = 19  # bond tangential stiffness per area, N/m^3
BOND_RADIUS = 20  # m
BOND_AREA = 21  # pi R_B^2, m^2
BOND_INERTIA = 22  # pi R_B^4 / 4 (= J / 2), m^4
BOND_SIGMA = 23  # normal (tension + bending) strength, Pa
BOND_TAU = 24  # shear strength, Pa
BOND_ZETA = 25  # critical-damping ratio of the bond springs
REBUILD_DISP2 = 26  # squared displacement that triggers a neighbour-list rebuild, m^2
V_LIMIT2 = 27  # squared speed above which the run counts as blown up, m^2/s^2
ESCAPE_MARGIN = 28  # how far beyond a wall or the floor a grain may be before blow-up, m
Y_CEILING = 29  # a grain above this y has been thrown out of the model, m
GRAVITY_X = 30  # m/s^2 along +x (0 in the slope model; tilts gravity to model an incline)
BOND_SOFTENING = 31  # post-peak softening of the bonds (0 = brittle; see sim.kernels.bond)
N_PARAMS = 32

# Layout of the plate's loading-frame vector ``frame (N_FRAME,)`` (SI): a plate on a compliant
# frame is a body of its own, tied by a spring and dashpot to the prescribed motion (the
# crosshead); FRAME_K = 0 is a rigid frame, the plate then moves exactly as prescribed.
FRAME_K = 0  # frame spring stiffness, N/m (0 = rigid)
FRAME_MASS = 1  # plate mass, kg
FRAME_C = 2  # dashpot in parallel with the spring, N s/m
FRAME_Y = 3  # plate bottom y, m (state)
FRAME_VY = 4  # plate vertical velocity, m/s (state; at the half step, as the grains')
N_FRAME = 5

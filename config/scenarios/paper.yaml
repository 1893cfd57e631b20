description: >
  The paper's simulation (Table 4): erf references, d1 = d2 = 0.002 sin(pi t) + 0.002 sin(10 pi t),
  additive fault mu(k+1) = mu(k) + T0 (-mu(k) + (5, 5, 5)) from t = 10 s, A1 = 0.02, zeta = 0.2,
  rho = rho2 = 0.1, T0 = 0.01 s, on the paper's Euler model.
duration: 30.0
plant: euler
sample_period: 0.01
model: {arm_length: 0.2, ixx: 0.03, iyy: 0.03, izz: 0.04, drag_coefficient: 0.4}
a1: [0.02, 0.02, 0.02]
zeta: [0.2, 0.2, 0.2]
rho: 0.1
rho2: 0.1
use_observer: true
discretization: euler
reference: {type: erf, amplitude: [1.5, 2.0, 0.0], rate: 0.3}
disturbance: {enabled: true, d1: true, d2: true, amplitudes: [0.002, 0.002], omegas: [3.141592653589793, 31.41592653589793]}
fault: {type: additive, magnitude: [5.0, 5.0, 5.0], onset_time: 10.0, time_constant: 1.0}

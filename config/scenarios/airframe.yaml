description: >
  The airframe scenario: roll and pitch (1 - cos) waves peaking at 0.2 rad at 0.5 Hz and 0.35 Hz,
  yaw an erf to 0.5 rad; an additive moment fault of 10% of each axis' authority
  (command_limit) rising from 5 s (time constant 0.2 s); 15 s. Combine with --airframe NAME.
duration: 15.0
gains: auto
plant: continuous
discretization: zoh
reference: {type: wave, amplitude: [0.2, 0.2, 0.5], frequencies: [0.5, 0.35], rate: 0.3}
disturbance: {enabled: false}
fault: {type: additive, relative: true, magnitude: [0.1, 0.1, 0.1], onset_time: 5.0,
        time_constant: 0.2}
command_limit: [30.0, 30.0, 30.0]

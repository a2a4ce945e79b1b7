description: 'GSM gain beta(delay, |A|) of the paper NC (--nc paper); rows: total
  loop delays [s] (pose age + expected downlink delay), columns: abs_a [1/m] of the
  tracked reference. Computed by ispace gsm-tune (worlds default, corridor, seeds
  1, 2, 4 runs per candidate, 2598 s wall); see ispace_experiments/gsm_tune.py.'
cost: mean over runs of e_mean + 0.25 e_max [m] + 0.002 T [s] + 0.5 missed + 0.5 collisions
delays: [0.0, 0.3, 0.6, 0.9, 1.2]
abs_a: [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
modes:
  gsm:
    gain:
    - [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    - [0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6]
    - [0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4]
    - [0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25]
    - [0.25, 0.2475, 0.2451, 0.2404, 0.2315, 0.2155, 0.1894, 0.1524, 0.1096]
    chosen:
    - delay: 0.0
      b0: 1.0
      k: 0.0
      cost_cm: 5.809
      tried:
      - {b0: 0.8, k: 0.0, cost_cm: 6.974}
      - {b0: 1.0, k: 0.0, cost_cm: 5.809}
      - {b0: 1.0, k: 0.02, cost_cm: 6.233}
    - delay: 0.3
      b0: 0.6
      k: 0.0
      cost_cm: 9.613
      tried:
      - {b0: 0.8, k: 0.0, cost_cm: 11.542}
      - {b0: 1.0, k: 0.0, cost_cm: 13.87}
      - {b0: 0.6, k: 0.0, cost_cm: 9.613}
      - {b0: 0.4, k: 0.0, cost_cm: 13.146}
      - {b0: 0.6, k: 0.02, cost_cm: 10.254}
    - delay: 0.6
      b0: 0.4
      k: 0.0
      cost_cm: 13.966
      tried:
      - {b0: 0.4, k: 0.0, cost_cm: 13.966}
      - {b0: 0.6, k: 0.0, cost_cm: 18.525}
      - {b0: 0.25, k: 0.0, cost_cm: 44.146}
      - {b0: 0.4, k: 0.02, cost_cm: 15.389}
    - delay: 0.9
      b0: 0.25
      k: 0.0
      cost_cm: 21.162
      tried:
      - {b0: 0.25, k: 0.0, cost_cm: 21.162}
      - {b0: 0.4, k: 0.0, cost_cm: 23.645}
      - {b0: 0.25, k: 0.02, cost_cm: 47.253}
    - delay: 1.2
      b0: 0.25
      k: 0.02
      cost_cm: 24.783
      tried:
      - {b0: 0.4, k: 0.0, cost_cm: 55.794}
      - {b0: 0.25, k: 0.0, cost_cm: 25.188}
      - {b0: 0.25, k: 0.02, cost_cm: 24.783}
      - {b0: 0.25, k: 0.1, cost_cm: 51.659}

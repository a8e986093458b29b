# The response model `preflab plan` used (docs/analysis.md); edit and pass back
# with --effect FILE.
scales:
  BA:
    means:
      cmaes-ig: 5.18
      cmaes: 4.69
      infogain: 4.48
    sd: 1.6207
    rho: 0.6872
    alpha: 0.97
  EOU:
    means:
      cmaes-ig: 5.5
      cmaes: 4.87
      infogain: 5.13
    sd: 1.2761
    rho: 0.43
    alpha: 0.89
block_rank:
  mean_ranks:
    cmaes-ig: 1.48
    cmaes: 0.89
    infogain: 0.63
  rho: 0.0
derivation:
  from: 'Dennler et al., RQ3: means, Hedges'' g and p of each pair (appendix table),
    Cronbach''s alpha; n = 14, 2 blocks'
  BA:
    g_paper:
    - 0.38
    - 0.41
    - 0.04
    g_fitted:
    - 0.32
    - 0.457
    - 0.137
    pooled_sd: 1.4886
    sd_of_differences: 0.9065
    pooled_rho: 0.8146
  EOU:
    g_paper:
    - 0.56
    - 0.29
    - -0.29
    g_fitted:
    - 0.567
    - 0.333
    - -0.234
    pooled_sd: 1.0791
    sd_of_differences: 0.9635
    pooled_rho: 0.6014
  block_rank:
    rho_fit_to_g:
    - 1.26
    - 1.75
    - 0.42
    g_at_rho:
    - 1.127
    - 1.658
    - 0.489

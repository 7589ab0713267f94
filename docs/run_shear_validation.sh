#!/usr/bin/env bash
# The capsule-in-shear sweep of docs/validation.md: Ca = mu gamma_dot a / G_s = 0.05, 0.075, 0.15, 0.3
# (mu gamma_dot a / E_s = 0.0167, 0.025, 0.05, 0.1). Writes out/shear_Ca*.h5; then plot with
# python docs/plot_shear_validation.py out/shear_Ca*.h5
set -euo pipefail
mkdir -p out
for ca in 0.05 0.075 0.15 0.3; do
  u=$(python -c "print($ca * 1.2124)")
  t=$(python -c "print(17 / ($ca * 75775))")     # gamma_dot t = 17
  squeezelab run scenes/shear_capsule.toml -o out/shear_Ca$ca.h5 \
    --set "geometry.lower_wall_velocity=[-$u, 0.0, 0.0]" --set "geometry.upper_wall_velocity=[$u, 0.0, 0.0]" \
    --set run.duration=$t --set output.series_interval=$(python -c "print($t / 60)") "$@"
done

#!/usr/bin/env bash
# A slot of about 8 minutes for issue 4 alone (session 10): the captured-plant CUDA test,
# the planning bench with the plant's step captured (fine and coarse sample worlds), then
# SMPC success tables of the presets in TABLES (default: the G1 hands preset, never run,
# and tire roll, cut at 45 of 50 in session 5), the time left shared out. G1 needs the
# holosoma packs in .assets.
source "$(dirname "$0")/common.sh"
# CHECKS=0 skips the test and the bench (both measured in session 11); TILED_BENCH=1 adds
# the planner at collection scale (issue 5's gap, about a minute)
[ "${CHECKS:-1}" = 1 ] && { check_captured_plant; measure_coarse_planning; }
[ "${TILED_BENCH:-0}" = 1 ] && measure_tiled_planning
plan_tables ${TABLES:-g1_box_push_hands spot_tire_roll_default}
mark "all done"
touch $W/ALL_DONE

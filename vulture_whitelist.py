"""vulture's whitelist: names it reports unused that the notebooks use, or that the package reaches
through another object, and the names frameworks dictate (a signal handler's ``signum``,
``__exit__``'s traceback). CI runs ``vulture visrl vulture_whitelist.py --min-confidence 80``;
``--min-confidence 60`` with this file lists the candidates for dead code. Not part of the package.
"""

_ = object()

iqm_table  # function, visrl/analysis/aggregate.py; used by the notebooks
performance_profiles  # function, visrl/analysis/aggregate.py; used by the notebooks
Findings  # class, visrl/analysis/claims.py; used by the notebooks
_.add_figure  # method, visrl/analysis/claims.py; used by the notebooks
_.compare  # method, visrl/analysis/claims.py; used by the notebooks
_.keep_inputs  # method, visrl/analysis/claims.py; used by the notebooks
_.not_tested  # method, visrl/analysis/claims.py; used by the notebooks
_.record_frame  # method, visrl/analysis/claims.py; used by the notebooks
condition_grid  # function, visrl/analysis/experiments.py; used by the notebooks
final_performance  # function, visrl/analysis/experiments.py; used by the notebooks
from_cache  # variable, visrl/analysis/experiments.py; used by the notebooks
total_training_steps  # function, visrl/analysis/experiments.py; used by the notebooks
blind_fraction_table  # function, visrl/analysis/options.py; used by the notebooks
consistency_table  # function, visrl/analysis/options.py; used by the notebooks
greedy_action_shares  # function, visrl/analysis/options.py; used by the notebooks
option_factor_table  # function, visrl/analysis/options.py; used by the notebooks
outlier_shares  # function, visrl/analysis/options.py; used by the notebooks
rule_agreement_per_run  # function, visrl/analysis/options.py; used by the notebooks
sensitivity_table  # function, visrl/analysis/options.py; used by the notebooks
narrow  # function, visrl/analysis/tables.py; used by the notebooks
published_value  # function, visrl/analysis/thesis.py; used by the notebooks
Proportion  # class, visrl/analysis/verdicts.py; used by the package (through another object)
RankOrder  # class, visrl/analysis/verdicts.py; used by the notebooks
Chapter01  # class, visrl/chapters/ch01_gridworld.py; used by the notebooks
DQ_EFFECT  # variable, visrl/chapters/ch01_gridworld.py; used by the notebooks
DQ_SD  # variable, visrl/chapters/ch01_gridworld.py; used by the notebooks
about_band  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
derived_side_by_side  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
shape_fit  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
shape_verdict  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
share_below  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
size_episodes  # variable, visrl/chapters/ch01_gridworld.py; used by the notebooks
size_episodes_60  # variable, visrl/chapters/ch01_gridworld.py; used by the notebooks
table41_runs  # function, visrl/chapters/ch01_gridworld.py; used by the notebooks
CELLS  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
Chapter02  # class, visrl/chapters/ch02_rooms.py; used by the notebooks
NoneAbove  # class, visrl/chapters/ch02_rooms.py; used by the notebooks
SmallSpread  # class, visrl/chapters/ch02_rooms.py; used by the notebooks
abs_dev  # function, visrl/chapters/rules.py; used by the notebooks
agreement_size  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
at_least_one  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
crosscheck_episodes  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
crosscheck_runs  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
crosscheck_size  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
crosscheck_test  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
episodes_one  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
episodes_two  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
extended_better_test  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
final_block_sd  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
greedy_episode  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
last_episode_steps  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
n_rule_random  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
needed_condition  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
needed_episodes  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
needed_runs  # variable, visrl/chapters/ch02_rooms.py; used by the notebooks
needed_summary  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
option_factor_test  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
run_measures  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
table1  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
time_summary  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
vs_rule  # function, visrl/chapters/ch02_rooms.py; used by the notebooks
Chapter03  # class, visrl/chapters/ch03_options.py; used by the notebooks
OPTION_COST_EFFECT  # variable, visrl/chapters/ch03_options.py; used by the notebooks
OPTION_COST_SD  # variable, visrl/chapters/ch03_options.py; used by the notebooks
Trend  # class, visrl/chapters/ch03_options.py; used by the notebooks
alphas  # variable, visrl/chapters/ch03_options.py; used by the notebooks
gamma_alpha_test  # function, visrl/chapters/ch03_options.py; used by the notebooks
gammas  # variable, visrl/chapters/ch03_options.py; used by the notebooks
map_spacing  # variable, visrl/chapters/ch03_options.py; used by the notebooks
n_reps  # variable, visrl/chapters/ch03_options.py; used by the notebooks
n_runs_two_goal  # variable, visrl/chapters/ch03_options.py; used by the notebooks
Chapter04  # class, visrl/chapters/ch04_corridor.py; used by the notebooks
beats_rule_test  # function, visrl/chapters/ch04_corridor.py; used by the notebooks
late_episode  # function, visrl/chapters/ch04_corridor.py; used by the notebooks
learning_curve  # function, visrl/chapters/ch04_corridor.py; used by the notebooks
learns_power  # function, visrl/chapters/ch04_corridor.py; used by the notebooks
path_runs  # variable, visrl/chapters/ch04_corridor.py; used by the notebooks
CLAIM_COMPONENT  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
Chapter05  # class, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
SPREAD_CONDITION  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
better_rule_table  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
camera_model_demo  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
declared_rules  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
det_frames  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
det_width  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
detection  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
example_frames_data  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
final_per_run  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
final_table  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learn_actions  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learn_best_for_yuv  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learn_width  # variable, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learning_conditions  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learning_detection  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learning_sd  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
learning_study  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
noise_free_exact  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
paired  # function, visrl/chapters/rules.py; used by the notebooks
per_draw_f1  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
yuv_reason_test  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
yuv_somewhere_evidence  # function, visrl/chapters/ch05_rgb_yuv.py; used by the notebooks
Chapter06  # class, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
OffsetClaim  # class, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
calibration_report  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
camera_episodes  # variable, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
declared_rules  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
derived_vs_defaults  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
first_final_table  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
greed_blocks  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
ideal_equals_simulation  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
learning_study  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
log_runs_table  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
n_camera_runs  # variable, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
offsets_by_checkpoint  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
per_run_finals  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
train_logs  # variable, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
transfer  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
transfer_offsets  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
transfer_runs  # variable, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
validation_logs_frame  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
variance_test  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
wait_fix_test  # function, visrl/chapters/ch06_sim_to_real.py; used by the notebooks
Chapter07  # class, visrl/chapters/ch07_deviations.py; used by the notebooks
alpha_action_ablation  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
alpha_action_effects  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
det_frames  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
det_strength  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
det_width  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
detection_ablation  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
detection_f1  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
gap_verdict  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
grid_runs  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
grid_sizes  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
judge_gap  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
room_ablation  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
room_cells  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
room_episodes_scale  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
settle_for_ratio  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
size_episodes  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
slug  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
summarise  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
time_ratio_study  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
time_runs  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
transfer_ablation  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
transfer_checkpoints  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
transfer_runs  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
transfer_scales  # variable, visrl/chapters/ch07_deviations.py; used by the notebooks
transfer_shape  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
with_verdicts  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
world_size_ablation  # function, visrl/chapters/ch07_deviations.py; used by the notebooks
print_rules  # function, visrl/core/notebook.py; used by the notebooks
_.leave  # attribute, visrl/core/progress.py; used by the notebooks
hold_yaw_jitter_rad  # variable, visrl/flight/calibration.py; used by the package (through another object)
pilot_turn_peak_rate_rad_s  # variable, visrl/flight/calibration.py; used by the package (through another object)
yaw_overshoot_frac  # variable, visrl/flight/calibration.py; used by the package (through another object)
yaw_time_constant_s  # variable, visrl/flight/calibration.py; used by the package (through another object)
EmulatedRoomEnv  # class, visrl/flight/env.py; used by the package (through another object)
VEHICLE_CLASSES  # variable, visrl/flight/plausibility.py; used by the package (through another object)
_.runs_of  # method, visrl/gridworld/engine.py; used by the notebooks
greedy_rollout  # function, visrl/gridworld/engine.py; used by the notebooks
performance  # function, visrl/gridworld/engine.py; used by the notebooks
policy_change  # function, visrl/gridworld/engine.py; used by the notebooks
GridWorldEnv  # class, visrl/gridworld/world.py; used by the package (through another object)
_.observation_space  # attribute, visrl/gridworld/world.py; used by the package (through another object)
corridor_final  # function, visrl/plots/corridor.py; used by the notebooks
corridor_learning  # function, visrl/plots/corridor.py; used by the notebooks
trajectory_grid  # function, visrl/plots/corridor.py; used by the notebooks
example_frames  # function, visrl/plots/detection.py; used by the notebooks
frame_grid  # function, visrl/plots/detection.py; used by the notebooks
group_f1_bars  # function, visrl/plots/detection.py; used by the notebooks
prf_curves  # function, visrl/plots/detection.py; used by the notebooks
rule_learning_curves  # function, visrl/plots/detection.py; used by the notebooks
alpha_actions  # function, visrl/plots/deviations.py; used by the notebooks
noise_space  # function, visrl/plots/deviations.py; used by the notebooks
room_table1  # function, visrl/plots/deviations.py; used by the notebooks
time_ratio  # function, visrl/plots/deviations.py; used by the notebooks
transfer_offsets  # function, visrl/plots/deviations.py; used by the notebooks
world_size  # function, visrl/plots/deviations.py; used by the notebooks
effect_bars  # function, visrl/plots/flight.py; used by the notebooks
final_boxes  # function, visrl/plots/flight.py; used by the notebooks
learning_curves  # function, visrl/plots/flight.py; used by the notebooks
real_log_overview  # function, visrl/plots/flight.py; used by the notebooks
room_trajectories  # function, visrl/plots/flight.py; used by the notebooks
transfer_boxes  # function, visrl/plots/flight.py; used by the notebooks
plot_ambiguity_map  # function, visrl/plots/gridworld.py; used by the notebooks
plot_distinct_states  # function, visrl/plots/gridworld.py; used by the notebooks
plot_heatmap  # function, visrl/plots/gridworld.py; used by the notebooks
plot_last_episodes_box  # function, visrl/plots/gridworld.py; used by the notebooks
plot_learning_curves  # function, visrl/plots/gridworld.py; used by the notebooks
plot_policy_change  # function, visrl/plots/gridworld.py; used by the notebooks
plot_sensitivity_curves  # function, visrl/plots/gridworld.py; used by the notebooks
camera_crosscheck_table  # function, visrl/plots/learning.py; used by the notebooks
plot_episodes_needed  # function, visrl/plots/learning.py; used by the notebooks
plot_final_box  # function, visrl/plots/learning.py; used by the notebooks
plot_learning_curves  # function, visrl/plots/learning.py; used by the notebooks
plot_room_profiles  # function, visrl/plots/learning.py; used by the notebooks
plot_time_comparison  # function, visrl/plots/learning.py; used by the notebooks
greedy_action_bars  # function, visrl/plots/options.py; used by the notebooks
outlier_share_plot  # function, visrl/plots/options.py; used by the notebooks
penalty_curves  # function, visrl/plots/options.py; used by the notebooks
sensitivity_plot  # function, visrl/plots/options.py; used by the notebooks
blind_map_slider  # function, visrl/plots/widgets.py; used by the notebooks
policy_slider  # function, visrl/plots/widgets.py; used by the notebooks
rule_based_episodes  # function, visrl/room/controllers.py; used by the notebooks
corridor_condition  # function, visrl/room/corridor.py; used by the notebooks
rule_based_corridor  # function, visrl/room/corridor.py; used by the notebooks
_.observation_space  # attribute, visrl/room/env.py; used by the package (through another object)
agreement_check  # function, visrl/vision/cameras/agreement.py; used by the notebooks
agreement_summary  # function, visrl/vision/cameras/agreement.py; used by the notebooks
state_index  # function, visrl/vision/encoder.py; used by the package (through another object)

# frameworks
signum  # signal handler argument (signal.signal)
tb  # __exit__ argument
_.CACHE_DIR  # numba's config attribute (visrl/core/compiled.py), read by numba
# kept for the tests that check real data paths

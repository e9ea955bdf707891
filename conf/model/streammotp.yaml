# StreamMOTP (paper section III). Fields of streammotp.model.config.ModelConfig; lengths in m, times in s.
# The paper gives no widths: sized so one online step at 200 objects fits a 50 ms budget on one CPU core
# (python -m bench bench_model); model=streammotp_deep is the wider, deeper one. Sizes compared: README,
# "Model sizes".
name: streammotp
dim: 96               # D, latent width
heads: 4
num_layers: 2         # L interaction layers (Eq. 5), each cross- then self-attention, both branches
ffn_mult: 2
neighbours: 8         # top-k neighbours per attention (memory N*k, not N^2)
radius: 50.0          # neighbours farther than this are ignored (null: top-k only)
num_modes: 6          # K
pred_layers: 1        # decoder layers of each GMM predictor (Eq. 7-9); >1 refines from the previous layer's endpoints
history_len: ${oc.select:data.history_len,4}   # Th
future_len: ${oc.select:data.future_len,12}    # Tf (tracklet branch predicts Tf+1)
dt: 0.5               # keyframe spacing (s): prediction steps and the time gap of a lost tracklet, in frames
num_classes: 7
memory_len: 2         # F; 0 = no memory bank (ablation)
memory_max_age_s: 3.0 # a track's memory is dropped once its newest entry is older than this
stpe: true            # false = absolute coordinates encoded as ordinary attributes (ablation)
stpe_freqs: 8         # sinusoidal frequencies of the STPE offset (dx, dy) before its MLP; 0 = raw offsets only
dual_stream: true     # false = single-frame predictor, no tracklet branch (ablation)
dual_tokens: mode     # mode: K tokens per agent, each encoding its mode's Tf steps (12x cheaper); step: K*Tf tokens, as Eq. 8 prints
infer_assoc: hard     # association used by the dual stream in eval mode: hard (mutual argmax) | soft
vel_flag: false       # extension: a "velocity known" input, false for detectors without velocities (velocity zeroed)
vel_dropout: 0.0      # ... training frames lose their velocities with this probability (one model serves both)
geo_affinity: false   # extension: a learned pairwise term from the proposal's pose in the tracklet's predicted frame
geo_hidden: 32        # ... its MLP width
sinkhorn_iters: 20
uncertainty_bound: 6.0  # U <= bound (soft tanh bound); null = unbounded
uncertainty_floor: 0.0  # U >= floor (softplus), so e^-U <= 1: U can only discount an entry. null = symmetric
                        # (-bound, bound) as printed; that collapses onto the dustbins (losses.tracking_loss)
track_loss: nll       # nll: -A_opt . A_g / N_m (SuperGlue; U unused) | heteroscedastic: (-A_opt e^-U + U) . A_g / N_m,
                      # the paper's form; its optimum U = log(-A_opt) weighs each entry by 1/NLL, so the hard matches
                      # starve and the plan drifts onto the dustbins even with the floor (docs/tracking.md)
motion_prior: none    # extension: cv = modes as residuals over the constant-velocity path (detector or track velocity)
free_modes: 0         # ... how many of the K modes (the last ones) stay absolute, off the prior
pred_loss: wta        # wta: best-mode NLL + mode classification | mixture: full GMM NLL (Eq. 10)
mode_target_temp: null  # wta's classification target: null = the closest mode (hard) | metres: softmax(-ADE_k / temp)
track_loss_weight: 30.0 # lambda of Eq. 12 (the paper gives no value; the summed per-step NLL is ~100x L_track,
                        # and under grad clipping a smaller lambda starves the association)
track_loss_norm: matches  # N_m = real matched pairs (the paper) | all: every 1 of A_g (matches + dustbin entries, ~4x more)
pos_scale: 10.0       # metres per unit of relative positions fed to MLPs
abs_pos_scale: 100.0  # metres per unit of absolute positions (stpe=false only)
vel_scale: 10.0
time_scale: 1.0
num_freqs: 8          # sinusoidal encoding frequencies
log_sigma_min: -4.0
log_sigma_max: 5.0

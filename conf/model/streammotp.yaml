# StreamMOTP (paper section III). Fields of streammotp.model.config.ModelConfig; lengths in m, times in s.
name: streammotp
dim: 128              # D, latent width
heads: 8
num_layers: 2         # L interaction layers (Eq. 5), each cross- then self-attention, both branches
ffn_mult: 2
neighbours: 16        # top-k neighbours per attention (memory N*k, not N^2)
radius: 50.0          # neighbours farther than this are ignored (null: top-k only)
num_modes: 6          # K
pred_layers: 2        # decoder layers of each GMM predictor (Eq. 7-9)
history_len: ${oc.select:data.history_len,4}   # Th
future_len: ${oc.select:data.future_len,12}    # Tf (tracklet branch predicts Tf+1)
num_classes: 7
memory_len: 2         # F; 0 = no memory bank (ablation)
memory_max_age_s: 3.0 # a track's memory is dropped once its newest entry is older than this
stpe: true            # false = absolute coordinates encoded as ordinary attributes (ablation)
dual_stream: true     # false = single-frame predictor, no tracklet branch (ablation)
dual_tokens: mode     # mode: K tokens per agent, each encoding its mode's Tf steps (12x cheaper); step: K*Tf tokens, as Eq. 8 prints
infer_assoc: hard     # association used by the dual stream in eval mode: hard (mutual argmax) | soft
sinkhorn_iters: 20
uncertainty_bound: 6.0  # |U| <= bound (soft tanh bound); null = unbounded
pred_loss: wta        # wta: best-mode NLL + mode classification | mixture: full GMM NLL (Eq. 10)
track_loss_weight: 10.0 # lambda of Eq. 12 (the paper gives no value; the summed per-step NLL is ~10-100x L_track)
track_loss_norm: all  # N_m = all ones of A_g (matches + dustbin entries) | matches (real pairs only)
pos_scale: 10.0       # metres per unit of relative positions fed to MLPs
abs_pos_scale: 100.0  # metres per unit of absolute positions (stpe=false only)
vel_scale: 10.0
time_scale: 1.0
num_freqs: 8          # sinusoidal encoding frequencies
log_sigma_min: -4.0
log_sigma_max: 5.0

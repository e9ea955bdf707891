# The `small` scale every sweep builds on (`scales: small: {base: small, overrides: [<delta>]}`): CPU,
# the synthetic town, the demo's model, a budget in optimizer steps. train.max_minutes is a safety cap
# only: a cell whose training hits it does not count (it is recorded FAILED, outside the table).
description: "synthetic town (data=synth: 24 train, 8 tune, 8 val scenes), the demo's model (dim 64, 1 interaction + 1 decoder layer, 8 neighbours), 288 optimizer steps (3 epochs of 96 windows of batch 4: every slice length up to 10 fills them), the demo's memory sampling schedule, whole-scene eval on the 8 val scenes; a cell that hits the 30 min safety cap does not count"
seeds: [0]
overrides: [data=synth, train.epochs=3, train.steps_per_epoch=96, train.batch_size=4, data.window_stride=2,
            train.lr=1.0e-3, train.val_max_windows=32, train.max_minutes=30, train.online_eval=false,
            train.progress_every=24,
            train.memory_sampling.start_epoch=0.25, train.memory_sampling.ramp_epochs=1,
            model.dim=64, model.heads=4, model.num_layers=1, model.pred_layers=1, model.neighbours=8]

# Sequential local launcher (Hydra's own; the default). One cell after another in this process.
#   make sweep SWEEP=slice_memory
_target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher

# The optimizer, built by the LightningModule's configure_optimizers as instantiate(optim)(parameters): AdamW with
# decoupled weight decay (the paper's fine-tuning: lr 1e-5; DUET's pretraining: 5e-5, betas (0.9, 0.98)). Any
# torch.optim class fits here (`optim._target_=torch.optim.SGD`, keys as its constructor names them).
_target_: torch.optim.AdamW
_partial_: true            # the parameters come from the module
lr: 1.0e-5
weight_decay: 0.01
betas: [0.9, 0.999]

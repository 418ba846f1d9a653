# Both CPU cores for one run: two data-parallel processes of one thread each (Lightning sets each spawned rank to
# cpu_count / processes threads). For the small models of the `quick` profile this gives about three times the
# episodes per second of one process on two threads, whose small ops barely parallelise.
defaults:
  - ddp
accelerator: cpu
devices: 2
strategy: ddp_spawn

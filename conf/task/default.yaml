# Step budgets per task (DUET / SAME's defaults, docs/architecture.md): training rollouts / evaluation rollouts.
r2r: {max_steps_train: 15, max_steps_eval: 15}
scalevln: {max_steps_train: 15, max_steps_eval: 15}
rxr_en: {max_steps_train: 20, max_steps_eval: 30}
reverie: {max_steps_train: 15, max_steps_eval: 15}
cvdn: {max_steps_train: 15, max_steps_eval: 30}
soon: {max_steps_train: 15, max_steps_eval: 20}
objnav: {max_steps_train: 20, max_steps_eval: 30}
r2r_ce: {max_steps_train: 20, max_steps_eval: 20}

- reward=clamp
- env=gap
- seed=0
- ~curriculum.terms.take_off.set
- '+curriculum.terms.take_off.set={agent.lr: 5.0e-5, agent.entropy_coef: 5.0e-4, agent.desired_kl:
  0.003}'
- progress=false
- budget.learner_threads=1
- evaluation.workers=1

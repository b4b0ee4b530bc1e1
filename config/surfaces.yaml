# Ground surfaces (Table 4). Surfaces of your own: a file of this format, named as FILE.yaml:NAME
# (README, "Your own robot"): name -> cof (>= 0), cor (0-1) with their source, and optionally
# adhesion_mn: the pull-off force per foot in mN (0, the paper's model, when absent).
format: microwalk-surfaces/1
surfaces:
  wood:  {cof: 0.27, cof_pm: 0.01, cor: 0.59, cor_pm: 0.04, source: "Table 4"}
  metal: {cof: 0.21, cof_pm: 0.04, cor: 0.57, cor_pm: 0.02, source: "Table 4"}

# Ground surfaces (Table 4). Surfaces of your own: a file of this format, named as FILE.yaml:NAME
# (README, "Your own robot"): name -> cof (>= 0), cor (0-1) with their source, and optionally
# adhesion_mn: the pull-off force per foot in mN (0, the paper's model, when absent).
# cor is a foot's: Table 4 measured it from each leg's sudden change in z velocity (LDV) with the
# robot trapped to move vertically only, and the model applies it at each foot (Eq. 7). A dropped
# robot's body rebounds on its legs' springs, by much the same on any surface.
format: microwalk-surfaces/1
surfaces:
  wood:  {cof: 0.27, cof_pm: 0.01, cor: 0.59, cor_pm: 0.04, source: "Table 4"}
  metal: {cof: 0.21, cof_pm: 0.04, cor: 0.57, cor_pm: 0.02, source: "Table 4"}

"""The 13-DOF automatic-transmission powertrain of Crowther et al. 2004, section 3.

Pure modules (numpy/scipy only) built on the network engine:

* :mod:`.ravigneaux` -- Willis velocity constraints of the two-stage Ravigneaux set, gear ratios;
* :mod:`.torque_converter` -- static torque-converter model (engine map, K(SR), TR(SR));
* :mod:`.vehicle` -- road load (eqs 30-32) and vehicle parameters consistent with Table 4;
* :mod:`.config` -- loading ``configs/at13.yaml`` into a :class:`~clutch_rig.network.Network`;
* :mod:`.shift` -- the 2-3 upshift: ``build_shift``, ``run_shift``, ``Phase`` and ``phase_of``;
* :mod:`.modes` -- modal analysis of any gear state.
"""

"""The operator station (``teleop view``): a web page served by viser with both arms drawn by
Pinocchio's ``ViserVisualizer`` (:mod:`.scene`), the live feed of a session (:mod:`.live`), the
drag handle and joint sliders that publish operator set-points (:mod:`.operate`), the plots and
status (:mod:`.plots`), replay of recordings (:mod:`.replay`) and the command line
(:mod:`.cli`)."""

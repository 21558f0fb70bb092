"""The hand as an input: an operator process (a browser station, a haptic device's driver, a
script) publishes set-points, the local site's hand (:mod:`teleopnet.operator.hand`) couples the
arm to them, and the site publishes what the hand feels. The messages are in
:mod:`teleopnet.operator.messages`."""

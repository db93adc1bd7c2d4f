"""How parts move: first-order dynamics of free parts (:mod:`.dynamics`), many parts with
contacts against each other, walls and fences (:mod:`.contact`, pymunk) and the push
function of a part against a wall (:mod:`.pushing`)."""

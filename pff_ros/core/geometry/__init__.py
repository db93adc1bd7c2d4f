"""Parts and the area they move on: validated polygons with their mass properties,
symmetry and poses (:mod:`.part`), the exact integrals behind lifted forces
(:mod:`.integrals`), the part library (:mod:`.library`) and a device's workspace and
fences (:mod:`.workspace`)."""

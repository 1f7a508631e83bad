v = findCp(d.id)
answer(v == null ? null : cpOut(v))

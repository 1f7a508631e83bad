audit(d.entry)
answer([ok: true])

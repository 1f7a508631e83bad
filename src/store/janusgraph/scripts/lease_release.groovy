// Ends d.holder's lease on d.name; leaves another holder's alone.
g.V().has('lease', 'lease_name', d.name).has('ns', ns).has('holder', d.holder).drop().iterate()
answer([ok: true])

// An HMI client of another OPC UA stack (node-opcua) for test/test_opcua_interop.py: connects to
// the twin's HMI server over Basic256Sha256 SignAndEncrypt with an X509 user identity, browses
// the crane's object, reads a value with its units and range, tries a write, then subscribes to
// one variable: a monitored item without a filter and one per DEADBAND ("type:value", type 1
// absolute, 2 percent of its EURange). Prints "subscribed" once each item's first value came,
// and the result as one JSON line (each item's changes) once the unfiltered one got `until`
// (or after `deadline_s`).
//   node hmi_client.js ENDPOINT CLIENT_URI CERT_PEM KEY_PEM PKI_DIR CRANE VARIABLE UNTIL DEADLINE_S [DEADBAND...]
"use strict";
const fs = require("fs");
const {
  OPCUAClient, MessageSecurityMode, SecurityPolicy, AttributeIds, UserTokenType, DataType, TimestampsToReturn,
  ClientSubscription, ClientMonitoredItem, DataChangeFilter, DataChangeTrigger,
} = require("node-opcua-client");
const { OPCUACertificateManager } = require("node-opcua-certificate-manager");
const { convertPEMtoDER, readCertificatePEM } = require("node-opcua-crypto");

const seconds = (date) => (date ? date.getTime() / 1000 : null);

async function main() {
  const [endpoint, clientUri, certFile, keyFile, pkiDir, crane, variable, until, deadlineS, ...deadbands] =
    process.argv.slice(2);
  // the server's certificate is checked by the secure channel's handshake; this trial client
  // takes it on first use
  const manager = new OPCUACertificateManager({ rootFolder: pkiDir, automaticallyAcceptUnknownCertificate: true });
  await manager.initialize();
  const client = OPCUAClient.create({
    applicationName: "ladle_twin node-opcua client", applicationUri: clientUri,
    securityMode: MessageSecurityMode.SignAndEncrypt, securityPolicy: SecurityPolicy.Basic256Sha256,
    certificateFile: certFile, privateKeyFile: keyFile, clientCertificateManager: manager,
    endpointMustExist: false, connectionStrategy: { maxRetry: 20, initialDelay: 250, maxDelay: 1000 },
  });
  const out = {};
  await client.connect(endpoint);
  try {
    const session = await client.createSession({
      type: UserTokenType.Certificate,
      certificateData: convertPEMtoDER(readCertificatePEM(certFile)),
      privateKey: fs.readFileSync(keyFile, "utf8"),
    });
    try {
      const ns = (await session.readNamespaceArray()).indexOf("urn:ladle-twin:hmi");
      const id = (name) => `ns=${ns};s=${crane}.${name}`;
      const browsed = await session.browse(`ns=${ns};s=${crane}`);
      out.children = browsed.references.map((r) => r.browseName.name).sort();
      const poured = await session.read({ nodeId: id("PouredMass"), attributeId: AttributeIds.Value });
      out.poured = { value: poured.value.value, status: poured.statusCode.name, type: DataType[poured.value.dataType],
                     source_time: seconds(poured.sourceTimestamp) };
      for (const ref of (await session.browse(id("PouredMass"))).references) {
        const name = ref.browseName.name;
        if (name === "EngineeringUnits" || name === "EURange") {
          out[name] = (await session.read({ nodeId: ref.nodeId, attributeId: AttributeIds.Value })).value.value.toJSON();
        }
      }
      out.write_status = (await session.write({ nodeId: id("PouredMass"), attributeId: AttributeIds.Value,
        value: { value: { dataType: DataType.Double, value: 0.0 } } })).name;
      const subscription = ClientSubscription.create(session, { requestedPublishingInterval: 50,
        requestedMaxKeepAliveCount: 20, requestedLifetimeCount: 200, publishingEnabled: true });
      const filters = [null, ...deadbands.map((d) => {
        const [type, value] = d.split(":").map(Number);
        return new DataChangeFilter({ trigger: DataChangeTrigger.StatusValue, deadbandType: type, deadbandValue: value });
      })];
      out.changes = filters.map(() => []);
      await new Promise((resolve) => {
        const timer = setTimeout(resolve, 1000 * Number(deadlineS));
        filters.forEach((filter, k) => {
          const item = ClientMonitoredItem.create(subscription, { nodeId: id(variable), attributeId: AttributeIds.Value },
            { samplingInterval: 0, queueSize: 100, discardOldest: true, filter }, TimestampsToReturn.Both);
          item.on("changed", (dv) => {
            out.changes[k].push([seconds(dv.sourceTimestamp), dv.value.value]);
            if (out.changes[k].length === 1 && out.changes.every((c) => c.length > 0)) {
              process.stdout.write("subscribed\n");
            }
            // the filtered items' last changes may be in the same publish response: a moment for them
            if (k === 0 && dv.value.value === Number(until)) { clearTimeout(timer); setTimeout(resolve, 200); }
          });
        });
      });
      await subscription.terminate();
    } finally {
      await session.close();
    }
  } finally {
    await client.disconnect();
  }
  process.stdout.write(JSON.stringify(out) + "\n");
}

main().catch((err) => { process.stderr.write(`${err.stack || err}\n`); process.exit(1); });

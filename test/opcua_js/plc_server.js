// A crane PLC of another OPC UA stack (node-opcua) for test/test_opcua_interop.py: serves the
// tags of a JSON file of events [[t_s, "Tag.Name", raw, lag_s], ...] as Double (or, text, String) variables
// ns=1;s=Tag.Name (node-opcua's own namespace), and writes each at epoch + t / rate + lag (Unix
// time) with SourceTimestamp epoch + t (crane time), as the PLC samples it: a tag with a lag
// reaches the server after the others of its sample. Security Basic256Sha256 SignAndEncrypt with
// the PLC's certificate and key (PEM), the clients trusted whose certificates are in
// PKI_DIR/trusted/certs, one user. Prints "started" once listening and "done" after the last
// event, then serves `hold_s` more.
//   node plc_server.js PORT EVENTS_JSON EPOCH RATE PKI_DIR HOLD_S CERT_PEM KEY_PEM APP_URI USER PASSWORD
"use strict";
const fs = require("fs");
const { OPCUAServer } = require("node-opcua-server");
const { DataType, StatusCodes, MessageSecurityMode, SecurityPolicy } = require("node-opcua-client");
const { OPCUACertificateManager } = require("node-opcua-certificate-manager");

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, Math.max(ms, 0)));

async function main() {
  const [port, eventsFile, epochS, rate, pkiDir, holdS, certFile, keyFile, applicationUri, user, password] =
    process.argv.slice(2);
  const events = JSON.parse(fs.readFileSync(eventsFile, "utf8"));
  const serverCertificateManager = new OPCUACertificateManager({ rootFolder: pkiDir });
  const server = new OPCUAServer({
    port: Number(port), resourcePath: "/plc", serverInfo: { applicationUri }, serverCertificateManager,
    certificateFile: certFile,
    privateKeyFile: keyFile, securityPolicies: [SecurityPolicy.Basic256Sha256],
    securityModes: [MessageSecurityMode.SignAndEncrypt], allowAnonymous: false,
    userManager: { isValidUser: (name, pass) => name === user && pass === password },
  });
  await server.initialize();
  const addressSpace = server.engine.addressSpace;
  const ns = addressSpace.getOwnNamespace();
  const plc = ns.addObject({ organizedBy: addressSpace.rootFolder.objects, browseName: "CranePLC" });
  const tags = {};
  // a tag whose values are text (the ladle tracking's) is a String variable, the others Double
  const typeOf = {};
  for (const [, name, raw] of events) typeOf[name] = typeof raw === "string" ? "String" : "Double";
  for (const name of Object.keys(typeOf)) {
    tags[name] = ns.addVariable({ componentOf: plc, nodeId: `s=${name}`, browseName: name, dataType: typeOf[name] });
    // no value before the first sample: a bridge must not take a made-up zero
    tags[name].setValueFromSource({ dataType: DataType[typeOf[name]], value: typeOf[name] === "String" ? "" : 0 },
                                  StatusCodes.BadWaitingForInitialData);
  }
  await server.start();
  process.stdout.write("started\n");
  const epoch = Number(epochS) * 1000;
  events.sort((a, b) => a[0] / Number(rate) + a[3] - (b[0] / Number(rate) + b[3]));
  for (const [t, name, raw, lag] of events) {
    await sleep(epoch + (1000 * t) / Number(rate) + 1000 * lag - Date.now());
    tags[name].setValueFromSource({ dataType: DataType[typeOf[name]], value: raw }, StatusCodes.Good,
                                  new Date(epoch + 1000 * t));
  }
  process.stdout.write("done\n");
  await sleep(1000 * Number(holdS));
  await server.shutdown(0);
}

main().catch((err) => { process.stderr.write(`${err.stack || err}\n`); process.exit(1); });
